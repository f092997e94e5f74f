"""When does the 9x9 maze need memory in closed loop? Success and Return against the plan horizon.

    python experiments/closed_loop_horizon.py [--episodes 500] [HORIZONS...]

For each horizon H, registers a 9x9 maze id with ``horizon=H`` (the harness scores registered ids
only; everything else about the episodes is the same: start, goal and burn-in come from the seed)
and scores ``walker`` and ``context-oracle`` closed loop (``--replan-every 1``) and ``oracle``
open loop on the first test episodes. Prints one line per (horizon, agent).
"""

from __future__ import annotations

import argparse
import os
import tempfile

from pomdp_plan_bench.registration import register
from pomdp_plan_bench.scoring.harness import ScoreConfig, score

AGENTS: tuple[tuple[str, int | None], ...] = (("walker", 1), ("context-oracle", 1), ("oracle", None))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("horizons", nargs="*", type=int, default=[12, 16, 24, 32, 48, 64, 128])
    parser.add_argument("--episodes", type=int, default=500)
    args = parser.parse_args()
    # Ids registered here have no dataset cards: point the split check at an empty folder.
    os.environ.setdefault("POMDP_BENCH_CARDS", tempfile.mkdtemp())
    print(f"{'horizon':>7}  {'agent':<16}{'replan':>7}  {'success':>15}  {'return':>17}  {'distance':>15}")
    for h in args.horizons:
        env_id = f"MemoryMaze2D-9x9-H{h}-v0"
        register(
            env_id,
            "pomdp_plan_bench.envs.maze.env:MemoryMaze2DEnv",
            task="pomdp_plan_bench.envs.maze.task:make_task",
            kwargs={"size": 9, "horizon": h},
        )
        for agent, k in AGENTS:
            m = score(
                ScoreConfig(env_id=env_id, agent=agent, episodes=args.episodes, replan_every=k, allow_repeat=True)
            ).metrics
            cells = [f"{m[n].mean:.4f} ± {m[n].stderr:.4f}" for n in ("success", "return", "distance")]
            print(f"{h:>7}  {agent:<16}{k or '-':>7}  {cells[0]:>15}  {cells[1]:>17}  {cells[2]:>15}", flush=True)


if __name__ == "__main__":
    main()
