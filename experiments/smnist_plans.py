"""Sample SMNIST plans as one picture: per test episode, the two digits as observed, their target
and the plan of each checkpoint, side by side.

    python experiments/smnist_plans.py --checkpoint x0=runs/smnist-tf-x0/model.pt \
        --checkpoint eps=runs/smnist-tf-eps/model.pt --episodes 6 --out docs/img/smnist-plans.png

Episode i is the env's test episode `reset(seed=i)`, the i-th episode `pomdp-bench score` plays;
each agent plans once from the burn-in and its plan is played open loop. The panels are the env's
own `render()` (x1, x2, target, plan); the caption row names the columns.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import pomdp_plan_bench  # noqa: F401  (registers the envs)
from pomdiffuser.agent import load
from pomdp_plan_bench.scoring.episodes import episode_agent_seed

PANEL = 112
GAP = 4


def play(env: gym.Env, agent, seed: int) -> np.ndarray:
    """Play one open-loop plan from episode `seed`; the env's final render."""
    obs, info = env.reset(seed=seed)
    if hasattr(agent, "reset"):
        agent.reset(episode_agent_seed(0, seed))  # as `pomdp-bench score --seed 0` seeds it
    plan = agent.plan(info["context"], obs, None)
    for action in plan.actions:
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    return env.render()


def panel(frame: np.ndarray, k: int) -> np.ndarray:
    return frame[:, k * (PANEL + GAP) : k * (PANEL + GAP) + PANEL]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", action="append", required=True, metavar="LABEL=PATH")
    p.add_argument("--env", default="SMNIST-v0")
    p.add_argument("--episodes", type=int, default=6)
    p.add_argument("--out", default="smnist-plans.png")
    args = p.parse_args()
    models = [c.split("=", 1) for c in args.checkpoint]
    env = gym.make(f"pomdp_plan_bench:{args.env}", split="test", render_mode="rgb_array")
    agents = [(label, load(None, Path(path), seed=0)) for label, path in models]
    for _, agent in agents:  # as the harness does from the task: regressed actions stay in the space
        agent.action_bounds = (env.action_space.low, env.action_space.high)
    gap = np.full((PANEL, GAP, 3), 255, dtype=np.uint8)
    rows = []
    for i in range(args.episodes):
        frames = [play(env, agent, i) for _, agent in agents]
        cells = [panel(frames[0], 0), panel(frames[0], 1), panel(frames[0], 2)] + [panel(f, 3) for f in frames]
        rows.append(np.concatenate([x for c in cells for x in (c, gap)][:-1], axis=1))
    hgap = np.full((GAP, rows[0].shape[1], 3), 255, dtype=np.uint8)
    grid = np.concatenate([x for r in rows for x in (r, hgap)][:-1], axis=0)
    header = ["x1", "x2", "target"] + [f"plan: {label}" for label, _ in models]
    image = with_header(grid, header)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    image.save(out)
    print(f"wrote {out} ({args.episodes} episodes, columns: {', '.join(header)})")


def with_header(grid: np.ndarray, names: list[str]):
    """The grid under a white caption row naming each column."""
    from PIL import Image, ImageDraw

    height = 20
    image = Image.new("RGB", (grid.shape[1], grid.shape[0] + height), "white")
    image.paste(Image.fromarray(grid), (0, height))
    draw = ImageDraw.Draw(image)
    for k, name in enumerate(names):
        draw.text((k * (PANEL + GAP) + 4, 4), name, fill="black")
    return image


if __name__ == "__main__":
    main()
