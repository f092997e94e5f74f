"""Planned against executed joint trajectories on Blind Color Matching, one picture per checkpoint.

    python experiments/bcm_plans.py runs/bcm-ssm-x0/model.pt --episodes 0 1 --out docs/img/bcm-ssm-plans.png

Episode i is the env's test episode `reset(seed=i)`, the i-th episode `pomdp-bench score` plays.
The agent plans once from the burn-in and its plan is played open loop, as the score does. Per
joint, three curves over the plan's steps: the expert's own run from the same state (what the
data says the last cube's placing looks like), the joint positions the plan imagined, and the
ones the robot reached executing the plan's actions, two panels across, for the joints that move
(the title names those that stay put). Each panel's title gives the cubes the run placed.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import pomdp_plan_bench  # noqa: F401  (registers the envs)
from pomdiffuser.agent import load
from pomdp_plan_bench.scoring.episodes import episode_agent_seed

JOINTS = 7  # observation[0:7]: joint positions (rad)


@dataclass(frozen=True)
class JointRuns:
    """One episode's joint positions (steps, 7) by who produced them, and the cubes each run placed."""

    expert: np.ndarray
    planned: np.ndarray
    executed: np.ndarray
    expert_placed: int
    executed_placed: int


def play(env: gym.Env, actions: np.ndarray, seed: int) -> tuple[np.ndarray, int]:
    """Reset to episode `seed` and play `actions` open loop: (joint positions per step, cubes placed)."""
    obs, info = env.reset(seed=seed)
    joints, placed = [obs[:JOINTS]], int(info["placed"])
    for action in actions:
        obs, _, terminated, truncated, info = env.step(np.asarray(action, np.float32))
        joints.append(obs[:JOINTS])
        placed = int(info["placed"])
        if terminated or truncated:
            break
    return np.stack(joints), placed


def runs_of(env: gym.Env, agent, seed: int) -> JointRuns:
    """The expert's, the planned and the executed joint trajectories of test episode `seed`."""
    obs, info = env.reset(seed=seed)
    agent.reset(episode_agent_seed(0, seed))  # as `pomdp-bench score --seed 0` seeds it
    plan = agent.plan(info["context"], obs, None)
    start = len(info["context"].actions)
    expert_actions = env.unwrapped.expert_actions()[start:]
    expert, expert_placed = play(env, expert_actions, seed)
    executed, executed_placed = play(env, plan.actions, seed)
    planned = np.asarray(plan.observations)[:, :JOINTS]
    return JointRuns(expert, planned, executed, expert_placed, executed_placed)


def moving_joints(runs: list[tuple[int, JointRuns]], threshold: float = 0.05) -> list[int]:
    """The joints whose expert trajectory spans more than `threshold` rad in some episode."""
    return [j for j in range(JOINTS) if any(np.ptp(r.expert[:, j]) > threshold for _, r in runs)]


def figure(runs: list[tuple[int, JointRuns]], title: str, out: Path, columns: int = 2) -> None:
    """Panels of `columns` across (legible at the docs' width): per episode, each joint that moves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    joints = moving_joints(runs) or list(range(JOINTS))
    panels = [(seed, r, j) for seed, r in runs for j in joints]
    rows = -(-len(panels) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.0 * columns, 2.3 * rows + 0.5), squeeze=False)
    for ax, (seed, r, j) in zip(axes.flat, panels):
        ax.plot(r.expert[:, j], color="0.6", lw=2.2, label="expert")
        ax.plot(r.planned[:, j], color="tab:blue", lw=1.3, label="planned")
        ax.plot(r.executed[:, j], color="tab:red", lw=1.0, ls="--", label="executed")
        ax.set_title(f"episode {seed} (placed {r.executed_placed}/3): joint {j + 1}", fontsize=10)
        ax.set_ylabel("rad", fontsize=9)
        ax.tick_params(labelsize=8)
    for ax in axes.flat[len(panels) :]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=8, loc="best")
    still = [j + 1 for j in range(JOINTS) if j not in joints]
    note = f" (joints {', '.join(map(str, still))} stay within 0.05 rad)" if still else ""
    fig.suptitle(title + note, fontsize=10)
    fig.supxlabel("plan step", fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoint", type=Path)
    p.add_argument("--env", default="BlindColorMatching-v0")
    p.add_argument("--episodes", type=int, nargs="+", default=[0, 1])
    p.add_argument("--title", default=None, help="the figure's title (default: the checkpoint's path)")
    p.add_argument("--out", type=Path, default=Path("bcm-plans.png"))
    args = p.parse_args()
    env = gym.make(f"pomdp_plan_bench:{args.env}", split="test")
    agent = load(None, args.checkpoint, seed=0)
    agent.action_bounds = (env.action_space.low, env.action_space.high)  # as the harness does from the task
    runs = [(seed, runs_of(env, agent, seed)) for seed in args.episodes]
    figure(runs, args.title or str(args.checkpoint), args.out)
    for seed, r in runs:
        gap = float(np.abs(r.planned[: len(r.executed)] - r.executed[: len(r.planned)]).mean())
        print(
            f"episode {seed}: placed {r.executed_placed}/3 (expert {r.expert_placed}/3), "
            f"mean |planned - executed| {gap:.3f} rad"
        )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
