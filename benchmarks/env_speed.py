"""Steps per second of MemoryMaze2D (single env through gymnasium.make, and the native vector env)
next to MiniGrid's MiniGrid-MemoryS13-v0, measured in the same run, random actions, mode="explore".

    python benchmarks/env_speed.py [--steps 200000] [--num-envs 256] [--size 9]

Targets (issue 2): single env >= 30x MiniGrid's single-env steps/s; native vector env
>= 5 million env-steps/s at 256 envs on one core. Resets are included in every figure.
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

import pomdp_plan_bench  # noqa: F401  (registers the ids)
from pomdp_plan_bench.registration import ENTRIES


def current_id(name: str) -> str:
    """The registered id of `name`'s newest version (e.g. "MemoryMaze2D-9x9" -> "MemoryMaze2D-9x9-v2")."""
    ids = [e.id for e in ENTRIES if e.id.rsplit("-v", 1)[0] == name]
    return max(ids, key=lambda i: int(i.rsplit("-v", 1)[1]))


def single_env_rate(env: gym.Env, steps: int, seed: int = 0) -> float:
    """Env steps per second over `steps` random actions (Python ints), resetting as episodes end."""
    actions = np.random.default_rng(seed).integers(0, env.action_space.n, steps).tolist()
    env.reset(seed=seed)
    step = env.step
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def vector_env_rate(env: gym.vector.VectorEnv, steps: int, seed: int = 0) -> float:
    """Env steps per second (num_envs per call) over `steps` batched calls; autoreset included."""
    actions = np.random.default_rng(seed).integers(0, 4, (steps, env.num_envs))
    env.reset(seed=seed)
    step = env.step
    start = time.perf_counter()
    for a in actions:
        step(a)
    return steps * env.num_envs / (time.perf_counter() - start)


def reset_rate(env: gym.Env, resets: int) -> float:
    """Seeded resets per second (plan mode: maze, BFS burn-in and goal included)."""
    env.reset(seed=0)
    start = time.perf_counter()
    for seed in range(1, resets + 1):
        env.reset(seed=seed)
    return resets / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200_000, help="single-env steps per measurement")
    parser.add_argument("--vector-steps", type=int, default=4_000, help="batched calls for the vector env")
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--size", type=int, default=9, choices=(9, 15))
    parser.add_argument("--minigrid-steps", type=int, default=30_000)
    args = parser.parse_args()
    env_id = current_id(f"MemoryMaze2D-{args.size}x{args.size}")

    import minigrid  # noqa: F401  (registers MiniGrid ids)

    mg_env = gym.make("MiniGrid-MemoryS13-v0")
    mg_single = single_env_rate(mg_env, args.minigrid_steps)
    mg_env.close()

    ours_single = single_env_rate(gym.make(env_id, mode="explore"), args.steps)
    ours_raw = single_env_rate(gym.make(env_id, mode="explore").unwrapped, args.steps)
    vec = gym.make_vec(env_id, num_envs=args.num_envs, vectorization_mode="vector_entry_point", mode="explore")
    ours_vec = vector_env_rate(vec, args.vector_steps)
    vec.close()

    rows = [
        ("MiniGrid-MemoryS13-v0, gymnasium.make", mg_single),
        (f"{env_id} explore, gymnasium.make", ours_single),
        (f"{env_id} explore, unwrapped", ours_raw),
        (f"{env_id} explore, native vector x{args.num_envs}", ours_vec),
    ]
    width = max(len(name) for name, _ in rows)
    print(f"{'configuration':<{width}}  {'steps/s':>12}  {'x MiniGrid':>10}")
    for name, rate in rows:
        print(f"{name:<{width}}  {rate:>12,.0f}  {rate / mg_single:>10.1f}")
    plan_resets = reset_rate(gym.make(env_id), 300)
    print(f"{env_id} plan-mode resets/s (burn-in included): {plan_resets:,.0f}; load average {os.getloadavg()[0]:.1f}")
    print(
        f"targets: single (make) >= 30x MiniGrid -> {'met' if ours_single >= 30 * mg_single else 'NOT met'}; "
        f"vector >= 5,000,000 -> {'met' if ours_vec >= 5e6 else 'NOT met'}"
    )


if __name__ == "__main__":
    main()
