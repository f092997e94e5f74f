"""Best-of-N plan selection on a maze's *validation* maps: success per (samples, tolerance), paired.

    python -m pomdiffuser.fit_plan_selection CHECKPOINT [--env MemoryMaze2D-9x9-v2] [--episodes 200] [--samples 1 4 16] [--tolerance 0.5] [--any]
    python -m pomdiffuser.fit_plan_selection CHECKPOINT --write OUT.pt --samples 32 --tolerance 0.5

Plays the checkpoint's agent open loop on the maze id ``--env`` (default ``MemoryMaze2D-9x9-v2``) with ``split="validation"``
(episode i is reset(seed=i), its planning seeded with i), once per setting, and prints success and
Return with standard errors and the paired success difference to the first setting. Settings are
chosen here, never on the test split. `--write` copies the checkpoint with the chosen
[plan.selection] (the last --samples and --tolerance), which `pomdp-bench score` then scores on test.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import gymnasium
import numpy as np

import pomdp_plan_bench  # noqa: F401  (registers the env ids)
from pomdiffuser.agent import PomdiffuserAgent, load, with_plan
from pomdp_plan_bench.errors import run_script
from pomdp_plan_bench.scoring.harness import make_task_spec

ENV_ID = "MemoryMaze2D-9x9-v2"
MOVES = ((-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0))  # the maze's odometry: one (row, col) move per action


def play(env: gymnasium.Env, agent: PomdiffuserAgent, seed: int) -> tuple[float, float]:
    """(success, return) of one open-loop episode (eq. 12's Return where the plan runs out)."""
    size = int(env.get_wrapper_attr("params").size)
    obs, info = env.reset(seed=seed)
    agent.reset(seed)
    plan = agent.plan(info["context"], obs, obs["goal"])
    total, distance = 0.0, None
    for action in plan.actions:
        obs, reward, terminated, truncated, step_info = env.step(int(action))
        total += float(reward)
        distance = step_info["distance"]
        if terminated or truncated:
            return float(distance == 0), total
    assert distance is not None  # a plan has at least one step
    return float(distance == 0), 1.0 - distance / (2 * size)  # plan exhausted: eq. 12's partial credit


def reached(env: gymnasium.Env, seed: int, actions: np.ndarray) -> bool:
    """Whether playing `actions` open loop from reset(seed) ends on the goal."""
    env.reset(seed=seed)
    distance = None
    for action in actions:
        _, _, terminated, truncated, info = env.step(int(action))
        distance = info["distance"]
        if terminated or truncated:
            break
    return distance == 0


def any_succeeds(env: gymnasium.Env, agent: PomdiffuserAgent, seed: int, n: int) -> float:
    """1.0 if any of the n plans the agent samples for this episode reaches the goal when played."""
    obs, info = env.reset(seed=seed)
    agent.reset(seed)
    agent.selection = dataclasses.replace(agent.selection, samples=n)
    sampled = agent.sample_plans(agent.inputs(info["context"], obs, obs["goal"]))
    assert sampled.actions is not None  # a maze model plans actions
    return float(any(reached(env, seed, actions[: agent.horizon]) for actions in sampled.actions.numpy()))


def main(argv: list[str] | None = None) -> None:
    """The command line (the module docstring)."""
    parser = argparse.ArgumentParser(
        prog="python -m pomdiffuser.fit_plan_selection", description=str(__doc__).splitlines()[0]
    )
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--env", default=ENV_ID, help="a MemoryMaze2D id whose validation maps choose the setting")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--samples", type=int, nargs="+", default=[1, 4, 16])
    parser.add_argument("--tolerance", type=float, nargs="+", default=[0.5])
    parser.add_argument(
        "--any",
        action="store_true",
        help="also print the share of episodes where any of the N samples reaches the goal (the most a chooser can get)",
    )
    parser.add_argument("--write", help="write a copy of CHECKPOINT that plans best-of-N with these settings, and stop")
    args = parser.parse_args(argv)
    if args.write:
        selection = {
            "samples": args.samples[-1],
            "select": "consistent",
            "odometry": [list(m) for m in MOVES],
            "tolerance": args.tolerance[-1],
        }
        out = with_plan(args.checkpoint, args.write, selection=selection)
        print(f"wrote {out}: best of {args.samples[-1]} by consistency, tolerance {args.tolerance[-1]}")
        return
    task = make_task_spec(args.env)
    env = gymnasium.make(args.env, split="validation", mode="plan")
    agent = load(task, args.checkpoint, seed=0)
    base = agent.selection
    settings = [(1, base.tolerance)] + [(n, t) for n in args.samples if n > 1 for t in args.tolerance]
    first = None
    print(
        f"{'samples':>7} {'tolerance':>9}  {'success %':>12}  {'return':>15}  {'Δ success vs N=1':>17}  {'s/plan':>6}"
    )
    for n, tol in settings:
        agent.selection = dataclasses.replace(
            base, samples=n, select="consistent" if n > 1 else "first", odometry=MOVES, tolerance=tol
        )
        t0 = time.perf_counter()
        res = np.array([play(env, agent, i) for i in range(args.episodes)])
        per = (time.perf_counter() - t0) / args.episodes
        s, r = res[:, 0], res[:, 1]
        first = s if first is None else first
        d = s - first
        se = lambda x: x.std(ddof=1) / np.sqrt(len(x))  # noqa: E731
        print(
            f"{n:>7} {tol:>9.2f}  {100 * s.mean():>5.1f} ± {100 * se(s):>4.1f}  {r.mean():.3f} ± {se(r):.3f}"
            f"  {100 * d.mean():>+6.1f} ± {100 * se(d):>4.1f}     {per:>6.2f}",
            flush=True,
        )
        if args.any and n > 1:
            hit = np.array([any_succeeds(env, agent, i, n) for i in range(args.episodes)])
            print(
                f"{'':>7} {'':>9}  any of {n} samples reaches the goal: {100 * hit.mean():.1f} ± {100 * se(hit):.1f} %",
                flush=True,
            )


if __name__ == "__main__":
    run_script(main)
