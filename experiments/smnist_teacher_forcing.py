"""The autoregressive SMNIST planner with and without teacher forcing, on the same test pairs.

    python experiments/smnist_teacher_forcing.py --checkpoint runs/smnist-ar-pixels/model.pt --episodes 100

Section 5.2 says the autoregressive Transformer predicts the next pixel perfectly under teacher
forcing but fails at inference from compounding errors. For each test episode (`reset(seed=i)`, as
`pomdp-bench score` plays them) this prints the pixel MSE to the target of
* teacher forcing: each pixel predicted from the true pixels before it (the training condition);
* the rollout: each pixel predicted from the model's own earlier pixels (what is scored);
* copying the previous true pixel, the trivial teacher-forced predictor, for scale;
as means with standard errors, the rollout paired against teacher forcing, and by quarter of the
plan (rows 0-6, 7-13, 14-20, 21-27 of the image), where compounding would show as growth.
Needs a checkpoint of `kind = "autoregressive"` with `plan_actions` (smnist-1.5k-ar-pixels-cpu.toml).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import pomdp_plan_bench  # noqa: F401  (registers the envs)
from pomdiffuser.agent import load
from pomdp_plan_bench.agents.context_oracle import SMNISTContextOracle
from pomdp_plan_bench.envs.smnist.env import ACTION_SCALE
from pomdp_plan_bench.scoring.harness import make_task_spec


def mean_se(x: np.ndarray) -> str:
    return f"{x.mean():.4f} ± {x.std(ddof=1) / np.sqrt(len(x)):.4f}"


@torch.no_grad()
def episode(env: gym.Env, agent, oracle: SMNISTContextOracle, seed: int) -> dict[str, np.ndarray]:
    """Per-pixel squared errors (784,) of teacher forcing, the rollout and copying, in target units."""
    obs, info = env.reset(seed=seed)
    context = info["context"]
    true = oracle.plan(context, obs, None).actions.astype(np.float32)  # (784, 1), the target / ACTION_SCALE
    plan_obs = [obs]
    for a in true[:-1]:
        obs, *_ = env.step(a)
        plan_obs.append(obs)
    target = true[:, 0] * ACTION_SCALE
    model, x = agent.model, agent.inputs(context, plan_obs[0], None)
    flat = agent.layout.flatten({k: np.stack([o[k] for o in plan_obs]) for k in plan_obs[0]})
    actions = model.normalize_actions(torch.from_numpy(true)[None])
    window = (model.normalize(x["context_obs"]), x["context_actions"], x["mask"])
    y = model._outputs(*window, model.normalize(torch.from_numpy(flat)[None]), actions[:, :-1], None)
    forced = (model.action_out(y) * model.action_std + model.action_mean)[0, :, 0].clamp(0, 1).numpy()
    rolled = agent.plan(context, plan_obs[0], None).actions[:, 0]
    copy = np.concatenate([[0.0], target[:-1]])
    return {
        "teacher forcing": (forced * ACTION_SCALE - target) ** 2,
        "rollout": (rolled * ACTION_SCALE - target) ** 2,
        "copy the previous true pixel": (copy - target) ** 2,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--env", default="SMNIST-v0")
    p.add_argument("--episodes", type=int, default=100)
    args = p.parse_args()
    agent = load(None, Path(args.checkpoint), seed=0)
    if getattr(agent.model, "action_out", None) is None:
        raise SystemExit(f"{args.checkpoint}: not an autoregressive checkpoint with plan_actions.")
    env = gym.make(f"pomdp_plan_bench:{args.env}", split="test")
    agent.action_bounds = (env.action_space.low, env.action_space.high)
    oracle = SMNISTContextOracle(make_task_spec(args.env))
    runs = [episode(env, agent, oracle, i) for i in range(args.episodes)]
    errors = {k: np.stack([r[k] for r in runs]) for k in runs[0]}  # (N, 784) each
    print(f"{args.checkpoint} on {args.env}, {args.episodes} test pairs: pixel MSE to the target (target units)")
    print(f"{'':30s} {'whole plan':>18s}   " + "   ".join(f"rows {q * 7:>2d}-{q * 7 + 6:<2d}" for q in range(4)))
    for name, err in errors.items():
        quarters = err.reshape(len(err), 4, 196).mean(-1)
        print(
            f"{name:30s} {mean_se(err.mean(1)):>18s}   " + "   ".join(f"{quarters[:, q].mean():9.4f}" for q in range(4))
        )
    diff = errors["rollout"].mean(1) - errors["teacher forcing"].mean(1)
    print(f"rollout - teacher forcing, paired: {mean_se(diff)}")


if __name__ == "__main__":
    main()
