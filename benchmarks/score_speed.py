"""How fast `pomdp-bench score` runs: episodes per second per env and agent, 1 vs N workers.

    python benchmarks/score_speed.py [--episodes 100] [--workers 2] [IDS...]

Prints one line per (env, agent, workers): wall time and episodes/s. The figures depend on the
machine; compare runs made on the same one.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time

from pomdp_plan_bench.scoring.harness import ScoreConfig, score


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("ids", nargs="*", default=["MemoryMaze2D-9x9-v0", "MemoryMaze2D-15x15-v0", "SMNIST-v0"])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--agents", default="random,oracle,context-oracle")
    args = parser.parse_args()
    # The benchmark measures the harness, not the split check: point it at an empty cards folder.
    os.environ.setdefault("POMDP_BENCH_CARDS", tempfile.mkdtemp())
    print(f"{'env':<34}{'agent':<16}{'workers':>8}{'wall s':>9}{'ep/s':>9}")
    for env_id in args.ids:
        # Warm-up: the first run pays for imports and the per-map table caches; do not time it.
        score(ScoreConfig(env_id=env_id, agent="random", episodes=args.episodes))
        for agent in args.agents.split(","):
            for workers in sorted({1, args.workers}):
                start = time.perf_counter()
                result = score(ScoreConfig(env_id=env_id, agent=agent, episodes=args.episodes, workers=workers))
                wall = time.perf_counter() - start
                print(f"{env_id:<34}{agent:<16}{workers:>8}{wall:>9.2f}{len(result.episodes) / wall:>9.1f}")


if __name__ == "__main__":
    main()
