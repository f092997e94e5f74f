"""No `TimeLimit` may silently cut a plan-mode episode (the scored task) short.

`gymnasium.make(id, max_episode_steps=N)` puts a `TimeLimit` around the env and tells the env
nothing, and a spec's additional wrapper would make `gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")` refuse the id; so a plan-mode `reset` looks for a TimeLimit around itself
among its callers (the frames above it on the stack) and raises if that limit is too short.
"""
from __future__ import annotations

import sys
from types import FrameType

import gymnasium as gym

from pomdp_plan_bench.errors import InvalidEnvArgument


def calling_time_limit(env: gym.Env) -> int | None:
    """The smallest `max_episode_steps` of the TimeLimit wrappers around `env` on the call stack."""
    frame: FrameType | None = sys._getframe(1)
    limits = []
    while frame is not None:
        caller = frame.f_locals.get("self")
        # Only wrappers of this env: a reset may run inside another env's (an oracle's twin).
        if isinstance(caller, gym.wrappers.TimeLimit) and caller.unwrapped is env:
            limits.append(caller._max_episode_steps)
        frame = frame.f_back
    return min(limits) if limits else None


def check_plan_time_limit(env: gym.Env, plan_steps: int) -> None:
    """InvalidEnvArgument if a TimeLimit calling `env.reset` would cut its `plan_steps`-step episode."""
    limit = calling_time_limit(env)
    if limit is not None and limit < plan_steps:
        raise InvalidEnvArgument(
            f"{type(env).__name__}: max_episode_steps={limit} would cut plan-mode episodes, which last up to {plan_steps} "
            f"steps after reset (the scored task); drop max_episode_steps, pass one >= {plan_steps}, or use "
            "mode='explore'.")
