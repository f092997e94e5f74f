"""How far a checkpoint's plan *decoder* lets an ideal plan get: the expert's own route, fed through it.

    python experiments/plan_ceiling.py baselines/checkpoints/memorymaze2d-9x9-longhorizon-latent-ssm-x0.pt \
        --env MemoryMaze2D-9x9-LongHorizon-v2 --episodes 200

On validation map i (reset(seed=i), as `learning_curve.py` plays them) the maze expert walks from
the plan start to the goal on a twin of the env; its observations, held at the goal to the model's
plan length as the training windows hold them, are what a perfect denoiser would sample. Each row
plays the actions a part of the checkpoint makes of them, open loop, on the real episode:

* `inverse dynamics`: the actions the checkpoint's inverse dynamics reads off the expert's
  observations (the ceiling of any observation-space plan);
* `autoencoder + inverse dynamics` (latent models): the same after the plan autoencoder encodes
  and decodes them (the ceiling of any latent plan), with the decoded views' mean squared error.

A success rate well under 100 % says the planner is not what limits the model: no sample of the
diffusion, however good, gets further than its decoder lets it. Nothing here reads the test split.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import gymnasium
import numpy as np
import torch

import pomdp_plan_bench  # noqa: F401  (registers the env ids)
from pomdiffuser.agent import load
from pomdp_plan_bench.agents.oracle import expert_rollout
from pomdp_plan_bench.scoring.harness import make_task_spec


def play(env: gymnasium.Env, seed: int, actions: np.ndarray) -> float:
    """1.0 where `actions`, played open loop from the plan start of episode `seed`, end on the goal."""
    env.reset(seed=seed)
    for action in actions:
        _, _, terminated, truncated, info = env.step(int(action))
        if terminated or truncated:
            return float(info["distance"] == 0)
    return 0.0


def held(obs: np.ndarray, length: int) -> np.ndarray:
    """(T, D) observations -> (length, D): cut, or held at the last one (the goal) as windows are."""
    if len(obs) >= length:
        return obs[:length]
    return np.concatenate([obs, np.repeat(obs[-1:], length - len(obs), axis=0)])


@dataclass(frozen=True)
class Ceiling:
    """Per-episode success of the expert's plans through each decoder, and the autoencoder's error."""

    plan_length: int
    success: dict[str, np.ndarray]  # decoder -> (episodes,) 1.0 where the actions reached the goal
    reconstruction_mse: np.ndarray | None  # (episodes,) normalized MSE of the decoded plans (latent)


def ceiling(checkpoint: Path, env_id: str, episodes: int, inverse_dynamics: Path | None = None) -> Ceiling:
    """The expert's plans of validation maps 0..episodes-1 through `checkpoint`'s decoders."""
    agent = load(make_task_spec(env_id), checkpoint, seed=0)
    model = agent.model
    reader = load(make_task_spec(env_id), inverse_dynamics, seed=0).model if inverse_dynamics else model
    # the plan's length in observations (a latent plan's steps each stand for `factor` of them)
    length = model.plan_len * (model.autoencoder.factor if model.autoencoder is not None else 1)
    env = gymnasium.make(env_id, split="validation")
    twin = gymnasium.make(env_id, split="validation")
    rows: dict[str, list[float]] = {"inverse dynamics": []}
    if model.latent:
        rows["autoencoder + inverse dynamics"] = []
    errors = []
    for i in range(episodes):
        obs, info = twin.reset(seed=i)
        route = expert_rollout(twin, obs, info, info["context"], length, seed=i)
        plan = torch.from_numpy(held(agent.layout.flatten(route.observations).astype(np.float32), length))[None]
        with torch.no_grad():
            rows["inverse dynamics"].append(play(env, i, reader.actions_for(plan)[0].numpy()))
            if model.latent:
                decoded = model.from_plan_space(model.to_plan_space(plan), plan[:, 0])
                errors.append(float(((model.normalize(decoded) - model.normalize(plan)) ** 2).mean()))
                rows["autoencoder + inverse dynamics"].append(play(env, i, reader.actions_for(decoded)[0].numpy()))
    env.close()
    twin.close()
    return Ceiling(length, {k: np.asarray(v) for k, v in rows.items()}, np.asarray(errors) if errors else None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--env", default="MemoryMaze2D-9x9-v2")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument(
        "--inverse-dynamics",
        type=Path,
        help="read the actions with this checkpoint's inverse dynamics (trained on the same dataset) instead: "
        "the autoencoder's ceiling alone, for a run stopped before its own inverse dynamics learned",
    )
    args = parser.parse_args()
    result = ceiling(args.checkpoint, args.env, args.episodes, args.inverse_dynamics)
    if args.inverse_dynamics:
        print(f"actions read by the inverse dynamics of {args.inverse_dynamics.name}")
    print(
        f"{args.checkpoint.name} on {args.env} validation, {args.episodes} episodes, "
        f"the expert's plans of {result.plan_length}:"
    )
    print("| decoder | success % | ± s.e. |\n|---|---:|---:|")
    for name, h in result.success.items():
        print(f"| {name} | {100 * h.mean():.1f} | {100 * h.std(ddof=1) / np.sqrt(len(h)):.1f} |")
    e = result.reconstruction_mse
    if e is not None:
        print(f"autoencoder reconstruction, normalized MSE: {e.mean():.4f} ± {e.std(ddof=1) / np.sqrt(len(e)):.4f}")


if __name__ == "__main__":
    main()
