"""Planning time per plan of trained checkpoints, side by side on the same test episodes.

    python benchmarks/plan_speed.py MemoryMaze2D-9x9-LongHorizon-v2 \\
        --checkpoint obs=runs/lh-ssm-x0/model.pt --checkpoint latent=runs/lh-latent-ssm-x0/model.pt --episodes 20

For each test episode (`reset(seed=i)`, the episodes `pomdp-bench score` plays) every checkpoint's
agent plans once from the burn-in, as the score does (its `[plan]` settings, one torch thread); the
seconds of each `plan` call are timed, the environment's reset is not. It prints the median and
the mean ± standard error per checkpoint, and each one's ratio to the first, measured in one
process, interleaved episode by episode, so load from other jobs falls on all of them alike.
Figures, not assertions.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import pomdp_plan_bench  # noqa: F401  (registers the envs)
from pomdiffuser.agent import load
from pomdp_plan_bench.scoring.episodes import episode_agent_seed
from pomdp_plan_bench.scoring.harness import make_task_spec
from pomdp_plan_bench.scoring.results import MetricSummary


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("env_id")
    p.add_argument("--checkpoint", action="append", required=True, metavar="LABEL=PATH")
    p.add_argument("--episodes", type=int, default=20)
    args = p.parse_args()
    env = gym.make(f"pomdp_plan_bench:{args.env_id}", split="test")
    task = make_task_spec(args.env_id)
    agents = [(label, load(task, Path(path), seed=0)) for label, path in (c.split("=", 1) for c in args.checkpoint)]
    seconds: dict[str, list[float]] = {label: [] for label, _ in agents}
    obs, info = env.reset(seed=args.episodes)  # one untimed plan each: the first call allocates and warms up
    for _, agent in agents:
        agent.plan(info["context"], obs, obs["goal"] if task.has_goal else None)
    for i in range(args.episodes):
        obs, info = env.reset(seed=i)
        for label, agent in agents:
            agent.reset(episode_agent_seed(0, i))
            start = time.perf_counter()
            agent.plan(info["context"], obs, obs["goal"] if task.has_goal else None)  # as the harness passes it
            seconds[label].append(time.perf_counter() - start)
    first = None
    print(f"{args.env_id}: seconds per plan over {args.episodes} test episodes")
    for label, values in seconds.items():
        s = MetricSummary.of(values)
        first = first or s.mean
        print(
            f"{label:24s} median {np.median(values):.4f}  mean {s.mean:.4f} ± {s.stderr:.4f}  x first {s.mean / first:.2f}"
        )


if __name__ == "__main__":
    main()
