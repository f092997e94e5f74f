"""Speed of the SMNIST envs: data load (cold and cached), reset in both modes, and step.

Run: python benchmarks/smnist_speed.py

Each step rate is also given against the MemoryMaze2D 9x9 unwrapped explore step, measured in the
same run (random actions, resets included), so the ratio holds on a loaded machine too.
"""

from __future__ import annotations

import tempfile
import time

import gymnasium as gym
import numpy as np
from env_speed import current_id, single_env_rate  # benchmarks/ is the script's folder

import pomdp_plan_bench  # noqa: F401  (registers the ids)
from pomdp_plan_bench.envs.smnist import mnist_source as ms

MAZE_ID = current_id("MemoryMaze2D-9x9")


def _per_call(fn, n: int) -> float:
    """Mean seconds per call of fn over n calls."""
    start = time.perf_counter()
    for i in range(n):
        fn(i)
    return (time.perf_counter() - start) / n


def maze_step_rate(steps: int = 200_000) -> float:
    """Unwrapped MemoryMaze2D-9x9 explore steps/s, random actions, resets included (as env_speed.py)."""
    return single_env_rate(gym.make(MAZE_ID, mode="explore").unwrapped, steps)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        ms.clear_memo()
        cold = _per_call(lambda i: ms.load_mnist(cache_dir=tmp), 1)
        ms.clear_memo()
        warm = _per_call(lambda i: ms.load_mnist(cache_dir=tmp), 1)
    print(
        f"embedded MNIST load: cold (parse CSV + write cache) {cold * 1e3:.0f} ms, from the .npy cache {warm * 1e3:.1f} ms"
    )
    maze = maze_step_rate()
    print(f"{MAZE_ID} unwrapped explore step: {1e6 / maze:.2f} us ({maze:,.0f} steps/s)")
    for env_id in ("SMNIST-v0", "SMNIST-3.5k-v0", "SMNIST-6.2k-v0"):
        plan_env = gym.make(env_id).unwrapped
        explore_env = gym.make(env_id, mode="explore").unwrapped
        reset_plan = _per_call(lambda i, env=plan_env: env.reset(seed=i), 200)
        reset_explore = _per_call(lambda i, env=explore_env: env.reset(seed=i), 200)
        action = np.zeros(1, dtype=np.float32)
        explore_env.reset(seed=0)
        n_steps = explore_env.total_steps
        step = _per_call(lambda i, env=explore_env, a=action: env.step(a), n_steps)
        print(
            f"{env_id:15s} L={plan_env.context_length:5d}  reset plan {reset_plan * 1e3:.3f} ms  "
            f"reset explore {reset_explore * 1e3:.3f} ms  step {step * 1e6:.2f} us "
            f"({1 / step:,.0f} steps/s, unwrapped; {1 / step / maze:.2f}x the maze step)"
        )


if __name__ == "__main__":
    main()
