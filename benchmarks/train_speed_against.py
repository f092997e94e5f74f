"""Training speed of this checkout against an earlier commit: real `pomdp-bench train` runs, side by side.

    python benchmarks/train_speed_against.py 8dd87a2 [--configs ssm tf-odometry] [--steps 400] [--rounds 2]
    python benchmarks/train_speed_against.py 8dd87a2 --threads 1     # per core: this checkout on one thread

For each 9x9 CPU config (baselines/configs/memorymaze2d-9x9-NAME-cpu.toml, each tree's own file),
each round trains it on the mini card (`python -m pomdiffuser.train CONFIG --dataset
memorymaze2d-9x9-mini --stop-after STEPS`) once with the earlier commit's code (exported with
`git archive` into a temporary folder) and once with this checkout's, alternately, and reads the
training log's clock: the steps/s over the log rows after the first `--skip` steps (those compile
a compiled scan and warm the caches). windows/s = steps/s x the config's batch size. A row gives
the median round; the ratio is this checkout's over the earlier commit's, measured in the same run.
Each run has the torch threads its tree's config gives it (the threads column); `--threads N` runs
this checkout's on N (`--set run.torch_threads=N`, which an earlier tree's command may not take).
Figures, not assertions; the training loop is the one users run, data sampling, EMA and logging
included.
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def export_tree(rev: str, dest: Path) -> Path:
    """The files of commit `rev` under `dest` (no .git)."""
    archive = subprocess.run(["git", "archive", rev], cwd=ROOT, check=True, capture_output=True).stdout
    dest.mkdir(parents=True)
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def config_value(config: Path, table: str, key: str) -> int | None:
    """The config's [table] key, following `base = ...` files; None where none sets it."""
    data = tomllib.loads(config.read_text())
    if key in data.get(table, {}):
        return int(data[table][key])
    if "base" in data:
        return config_value((config.parent / data["base"]).resolve(), table, key)
    return None


def steps_per_s(tree: Path, name: str, steps: int, skip: int, out: Path, threads: int | None) -> tuple[float, int]:
    """Train `name` for `steps` steps with `tree`'s code; steps/s after the first `skip` steps, by the log,
    and the torch threads of the run (`threads`, else the config's)."""
    config = tree / "baselines" / "configs" / f"memorymaze2d-9x9-{name}-cpu.toml"
    env = {**os.environ, "PYTHONPATH": f"{tree}{os.pathsep}{tree / 'baselines'}"}
    cmd = [sys.executable, "-m", "pomdiffuser.train", str(config), "--dataset", "memorymaze2d-9x9-mini"]
    cmd += ["--stop-after", str(steps), "--quiet", "--out", str(out)]
    if threads is not None:
        cmd += ["--set", f"run.torch_threads={threads}"]
    run = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if run.returncode != 0:
        raise SystemExit(f"training {name} in {tree} failed:\n{run.stderr[-2000:]}")
    with open(out / "log.csv") as f:
        rows = [(int(r["step"]), float(r["seconds"])) for r in csv.DictReader(f)]
    first = next(r for r in rows if r[0] >= skip)
    last = rows[-1]
    # the earlier trees kept torch_threads in [train]
    configured = config_value(config, "run", "torch_threads") or config_value(config, "train", "torch_threads")
    used = threads or configured or torch_default_threads(env)
    return (last[0] - first[0]) / (last[1] - first[1]), used


def torch_default_threads(env: dict[str, str]) -> int:
    """The threads torch runs on when a run leaves the count to it (what an older tree records as 0)."""
    cmd = [sys.executable, "-c", "import torch; print(torch.get_num_threads())"]
    return int(subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rev", help="the earlier commit (e.g. the code at an issue's filing)")
    p.add_argument("--configs", nargs="+", default=["ssm", "tf-odometry"])
    p.add_argument("--steps", type=int, default=400, help="steps of each training run")
    p.add_argument("--skip", type=int, default=100, help="steps before the timed part (compile, warm-up)")
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--threads", type=int, help="torch threads of this checkout's runs (default: its config's)")
    args = p.parse_args(argv)
    if args.skip >= args.steps:
        raise SystemExit(f"--skip {args.skip} must be below --steps {args.steps}")

    with tempfile.TemporaryDirectory(prefix="train-speed-") as tmp:
        old = export_tree(args.rev, Path(tmp) / "old")
        trees = {args.rev: old, "this checkout": ROOT}
        rates: dict[tuple[str, str], list[float]] = {}
        threads: dict[tuple[str, str], int] = {}
        for r in range(args.rounds):
            for name in args.configs:
                for label, tree in trees.items():
                    out = Path(tmp) / f"run-{r}-{name}-{label.replace(' ', '_')}"
                    ours = args.threads if tree is ROOT else None
                    rate, threads[(name, label)] = steps_per_s(tree, name, args.steps, args.skip, out, ours)
                    rates.setdefault((name, label), []).append(rate)
                    print(f"round {r + 1}: {name:12s} {label:14s} {rate:6.2f} steps/s", flush=True)
        load = os.getloadavg()[0]
        print(
            f"\nmedian of {args.rounds} rounds, {args.steps} steps each (timed after step {args.skip}); load {load:.1f}\n"
        )
        print("| config | code | threads | batch | steps/s | windows/s | x earlier |")
        print("|---|---|---:|---:|---:|---:|---:|")
        for name in args.configs:
            base = statistics.median(rates[(name, args.rev)])
            for label, tree in trees.items():
                sps = statistics.median(rates[(name, label)])
                config = tree / "baselines" / "configs" / f"memorymaze2d-9x9-{name}-cpu.toml"
                batch = config_value(config, "train", "batch_size")
                if batch is None:
                    raise SystemExit(f"{config}: no [train] batch_size in it or its bases")
                print(
                    f"| `memorymaze2d-9x9-{name}-cpu` | {label} | {threads[(name, label)]} | {batch} | {sps:.2f} | {sps * batch:.1f} | {sps / base:.2f} |"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
