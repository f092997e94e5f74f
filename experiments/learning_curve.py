"""A learning curve of one training run: validation success of its agent checkpoint at chosen steps.

    # beside `pomdp-bench train CONFIG --out RUN` (its checkpoint_every must divide each step):
    python experiments/learning_curve.py watch RUN --steps 3000 6000 12000 24000
    # then, or while it trains:
    python experiments/learning_curve.py score RUN --env MemoryMaze2D-9x9-v2 --episodes 200 --out RUN/curve.json

`watch` copies RUN/model.pt to RUN/model-STEP.pt each time the run writes it at one of the steps,
until the last step is kept. `score` plays each kept checkpoint on the *validation* maps
(reset(seed=i) for i < episodes, planning seeded with i, open loop, as `pomdp-bench score` plays
the test maps) with the sampling its config ships with, and prints success with its standard
error; the episodes are shared, so each row's difference from the previous one is paired. Nothing
here looks at the test split.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import gymnasium
import numpy as np
import torch

import pomdp_plan_bench  # noqa: F401  (registers the env ids)
from pomdiffuser.agent import load
from pomdp_plan_bench.scoring.harness import make_task_spec


def checkpoint_step(path: Path) -> int:
    """The training step an agent checkpoint was written at."""
    return int(torch.load(path, map_location="cpu", weights_only=True)["step"])


def watch(run: Path, steps: list[int], poll_s: float) -> None:
    """Keep RUN/model.pt as RUN/model-STEP.pt whenever the run writes it at one of `steps`."""
    model, seen = run / "model.pt", 0.0
    while not all((run / f"model-{s}.pt").is_file() for s in steps):
        if model.is_file() and model.stat().st_mtime != seen:
            time.sleep(2)  # the trainer renames the file into place; let a write settle
            seen = model.stat().st_mtime
            step = checkpoint_step(model)
            if step in steps and not (run / f"model-{step}.pt").is_file():
                shutil.copyfile(model, run / f"model-{step}.pt")
                print(f"kept step {step}", flush=True)
        time.sleep(poll_s)


def success(env_id: str, checkpoint: Path, episodes: int) -> np.ndarray:
    """(episodes,) 1.0 where the agent's open-loop plan reached the goal on validation map i."""
    agent = load(make_task_spec(env_id), checkpoint, seed=0)
    env = gymnasium.make(env_id, split="validation")
    out = np.zeros(episodes)
    for i in range(episodes):
        obs, info = env.reset(seed=i)
        agent.reset(i)
        plan = agent.plan(info["context"], obs, obs["goal"])
        for action in np.asarray(plan.actions).reshape(-1):
            obs, _, terminated, truncated, step_info = env.step(int(action))
            if terminated or truncated:
                out[i] = float(step_info["distance"] == 0)
                break
    env.close()
    return out


def score(run: Path, env_id: str, episodes: int, out: Path | None) -> None:
    kept = sorted(run.glob("model-*.pt"), key=lambda p: int(p.stem.split("-")[1]))
    rows, previous = [], None
    print("| step | validation success | ± s.e. | paired vs previous row | n |")
    print("|---:|---:|---:|---:|---:|")
    for path in kept:
        hits = success(env_id, path, episodes)
        se = float(hits.std(ddof=1) / np.sqrt(len(hits)))
        diff = ""
        if previous is not None:
            d = hits - previous
            diff = f"{d.mean():+.3f} ± {d.std(ddof=1) / np.sqrt(len(d)):.3f}"
        step = int(path.stem.split("-")[1])
        print(f"| {step} | {hits.mean():.3f} | {se:.3f} | {diff} | {len(hits)} |", flush=True)
        rows.append(
            {"step": step, "success": float(hits.mean()), "se": se, "n": len(hits), "per_episode": hits.tolist()}
        )
        previous = hits
    if out is not None:
        out.write_text(json.dumps({"env_id": env_id, "split": "validation", "rows": rows}, indent=1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    w = sub.add_parser("watch")
    w.add_argument("run", type=Path)
    w.add_argument("--steps", type=int, nargs="+", required=True)
    w.add_argument("--poll", type=float, default=20.0)
    s = sub.add_parser("score")
    s.add_argument("run", type=Path)
    s.add_argument("--env", default="MemoryMaze2D-9x9-v2")
    s.add_argument("--episodes", type=int, default=200)
    s.add_argument("--out", type=Path)
    args = parser.parse_args()
    if args.command == "watch":
        watch(args.run, sorted(args.steps), args.poll)
    else:
        score(args.run, args.env, args.episodes, args.out)


if __name__ == "__main__":
    main()
