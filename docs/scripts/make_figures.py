"""Make the pictures of the docs from the real envs (never drawn by hand).

    python docs/scripts/make_figures.py               # writes docs/img/*.png and *.gif
    python docs/scripts/make_figures.py --quick --out /tmp/img   # what CI runs: fewer seeds and frames

Every picture is an episode played by an agent through the same code as ``pomdp-bench render``
(``pomdp_plan_bench.render_episode``), on the test split, so a broken env render or a broken
expert fails this script, and its test.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from pomdp_plan_bench.render_episode import hstack, record_episode, save_gif, save_png, vstack

FAMILIES = ("smnist", "maze", "bcm")


def smnist(out: Path, quick: bool) -> list[Path]:
    """Context / target / plan strips (oracle and random plans), and a GIF of the plan being drawn."""
    seeds = (0,) if quick else (0, 1, 2)
    # One frame every 784 steps keeps the first and the last (the finished plan).
    rows = [record_episode("SMNIST-v0", seed=s, agent="oracle", every=784).frames[-1] for s in seeds]
    rows.append(record_episode("SMNIST-v0", seed=seeds[0], agent="random", every=784).frames[-1])
    if not quick:
        rows.append(record_episode("SMNIST-6.2k-v0", seed=0, agent="oracle", every=784).frames[-1])
    paths = [save_png(vstack(rows), out / "smnist-strips.png")]
    gif = record_episode("SMNIST-v0", seed=1, agent="oracle", every=196 if quick else 49)
    paths.append(save_gif(gif.frames, out / "smnist-oracle.gif", fps=6))
    return paths


def maze(out: Path, quick: bool) -> list[Path]:
    """Top-down maps with the 3x3 view and goal, and a GIF of an oracle (BFS on the true map) episode."""
    ids = ("MemoryMaze2D-9x9-v2",) if quick else ("MemoryMaze2D-9x9-v2", "MemoryMaze2D-15x15-v1")
    paths = []
    for env_id in ids:
        first = record_episode(env_id, seed=0, agent="oracle", max_steps=0).frames[0]
        name = re.sub(r"-v\d+$", "", env_id.removeprefix("MemoryMaze2D-")).lower()
        paths.append(save_png(first, out / f"maze-{name}.png"))
    gif = record_episode("MemoryMaze2D-9x9-v2", seed=1, agent="oracle", max_steps=4 if quick else None)
    paths.append(save_gif(gif.frames, out / "maze-oracle.gif", fps=4))
    return paths


def bcm(out: Path, quick: bool) -> list[Path]:
    """Camera frames along an expert (oracle) episode, as a strip and as a GIF."""
    every = 4 if quick else 8
    rec = record_episode("BlindColorMatching-v0", seed=0, agent="oracle", every=every, max_steps=8 if quick else None)
    picks = np.linspace(0, len(rec.frames) - 1, num=min(4, len(rec.frames))).round().astype(int)
    strip = hstack([rec.frames[i] for i in picks])
    paths = [save_png(strip, out / "bcm-frames.png")]
    paths.append(save_gif(rec.frames, out / "bcm-oracle.gif", fps=6))
    return paths


MAKERS: dict[str, Callable[[Path, bool], list[Path]]] = {"smnist": smnist, "maze": maze, "bcm": bcm}


def main(argv: list[str] | None = None) -> list[Path]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).resolve().parents[1] / "img",
        help="folder to write into (default docs/img)",
    )
    parser.add_argument("--quick", action="store_true", help="fewer seeds and frames (CI)")
    parser.add_argument("--only", default=",".join(FAMILIES), help=f"comma-separated subset of {FAMILIES}")
    args = parser.parse_args(argv)
    families = [f.strip() for f in args.only.split(",") if f.strip()]
    bad = [f for f in families if f not in MAKERS]
    if bad:
        parser.error(f"--only {','.join(bad)}: unknown; choose from {','.join(FAMILIES)}")
    args.out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for family in families:
        start = time.perf_counter()
        paths = MAKERS[family](args.out, args.quick)
        written += paths
        sizes = ", ".join(f"{p.name} ({p.stat().st_size // 1024} KiB)" for p in paths)
        print(f"{family}: {sizes} in {time.perf_counter() - start:.1f} s")
    return written


if __name__ == "__main__":
    main(sys.argv[1:])
