"""How fast `pomdp-bench score` runs: episodes per second per env and agent, 1 vs N workers, with the
agent in its own process (what `score` does) and, side by side, in the harness's process (the
harness before agents were isolated; kept as `ScoreConfig(isolate=False)` for this comparison only).

    python benchmarks/score_speed.py [--episodes 100] [--workers 2] [--agents random,context-oracle] [IDS...]
    # a shipped model, in its own process and in the harness's, over 100 episodes:
    python benchmarks/score_speed.py MemoryMaze2D-9x9-v2 --agents pomdiffuser.agent:load --workers 1 \
        --checkpoint baselines/checkpoints/memorymaze2d-9x9-tf-odometry-x0.pt

Prints one line per (env, agent, workers): episodes/s in process and isolated, and the isolated /
in-process ratio (medians over `--rounds` alternating rounds). The in-process side runs in this
process, its imports and the env's tables warm; `--fresh` runs each side in a fresh interpreter
instead, timed from its start (what a user waits for: the in-process side then imports the agent's
module, torch for a model, in the harness). The figures depend on the machine; compare runs made on the same one.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

from pomdp_plan_bench.registration import ENTRIES
from pomdp_plan_bench.scoring.harness import ScoreConfig, score


def current_id(name: str) -> str:
    """The registered id of `name`'s newest version (e.g. "MemoryMaze2D-9x9" -> "MemoryMaze2D-9x9-v2")."""
    ids = [e.id for e in ENTRIES if e.id.rsplit("-v", 1)[0] == name]
    return max(ids, key=lambda i: int(i.rsplit("-v", 1)[1]))


FRESH_RUN = """
import sys
from pomdp_plan_bench.scoring.harness import ScoreConfig, score
env_id, agent, episodes, workers, isolate, checkpoint = sys.argv[1:]
result = score(ScoreConfig(env_id=env_id, agent=agent, checkpoint=checkpoint or None, episodes=int(episodes),
                           workers=int(workers), isolate=isolate == "1", allow_repeat=True))
print(len(result.episodes))
"""


def _fresh_rate(
    env_id: str, agent: str, episodes: int, workers: int, isolate: bool, checkpoint: str | None
) -> tuple[float, float]:
    """`_rate` in a fresh interpreter, timed from its start to its exit."""
    args = [env_id, agent, str(episodes), str(workers), "1" if isolate else "0", checkpoint or ""]
    start = time.perf_counter()
    run = subprocess.run([sys.executable, "-c", FRESH_RUN, *args], capture_output=True, text=True)
    wall = time.perf_counter() - start
    if run.returncode != 0:
        raise SystemExit(f"scoring {agent} in a fresh interpreter failed:\n{run.stderr[-2000:]}")
    return wall, int(run.stdout.split()[-1]) / wall


def _rate(
    env_id: str, agent: str, episodes: int, workers: int, isolate: bool, checkpoint: str | None = None
) -> tuple[float, float]:
    start = time.perf_counter()
    result = score(
        ScoreConfig(
            env_id=env_id,
            agent=agent,
            checkpoint=checkpoint,
            episodes=episodes,
            workers=workers,
            isolate=isolate,
            allow_repeat=True,
        )
    )
    wall = time.perf_counter() - start
    return wall, len(result.episodes) / wall


def main() -> None:
    parser = argparse.ArgumentParser()
    default = [current_id("MemoryMaze2D-9x9"), current_id("MemoryMaze2D-15x15"), current_id("SMNIST")]
    parser.add_argument("ids", nargs="*", default=default)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--agents", default="random,context-oracle,memoryless")
    parser.add_argument(
        "--checkpoint", help="checkpoint handed to each agent (a model: --agents pomdiffuser.agent:load)"
    )
    parser.add_argument(
        "--fresh", action="store_true", help="each side in a fresh interpreter, its imports and start-up timed"
    )
    parser.add_argument(
        "--rounds", type=int, default=1, help="alternate in-process and isolated this many times; print the medians"
    )
    args = parser.parse_args()
    # The benchmark measures the harness, not the split check: point it at an empty cards folder.
    # (A checkpoint's training data is checked whatever the folder: keep the cards then.)
    if not args.checkpoint:
        os.environ.setdefault("POMDP_BENCH_CARDS", tempfile.mkdtemp())
    print(f"load average {os.getloadavg()[0]:.1f}" + (", each side in a fresh interpreter" if args.fresh else ""))
    print(f"{'env':<30}{'agent':<16}{'workers':>8}{'in-process ep/s':>17}{'isolated ep/s':>15}{'ratio':>8}")
    for env_id in args.ids:
        if not args.fresh:  # warm-up: the first run pays for imports and the per-map tables; not timed
            score(ScoreConfig(env_id=env_id, agent="random", episodes=args.episodes, isolate=False, allow_repeat=True))
            if args.checkpoint:  # and the model's imports and first forward passes
                _rate(env_id, args.agents.split(",")[0], 2, 1, False, args.checkpoint)
        for agent in args.agents.split(","):
            for workers in sorted({1, args.workers}):
                # Alternated, so a change of the machine's load falls on both sides alike.
                rate = _fresh_rate if args.fresh else _rate
                rates = [
                    (
                        rate(env_id, agent, args.episodes, workers, False, args.checkpoint)[1],
                        rate(env_id, agent, args.episodes, workers, True, args.checkpoint)[1],
                    )
                    for _ in range(args.rounds)
                ]
                before = statistics.median(r[0] for r in rates)
                after = statistics.median(r[1] for r in rates)
                ratio = statistics.median(r[1] / r[0] for r in rates)
                print(f"{env_id:<30}{agent:<16}{workers:>8}{before:>17.1f}{after:>15.1f}{ratio:>8.2f}")


if __name__ == "__main__":
    main()
