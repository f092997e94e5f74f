"""The oracle reference agent: the env's own expert, replayed on a twin of the episode.

It is the one agent that uses the privileged channel. From it, it takes the env id, the scoring
env's kwargs and the episode's reset seed, builds an identical twin env, resets it with the same
seed (every env of the suite is deterministic given its seed), and lets the env's scripted expert
(``make_expert``: BFS on the true map for the mazes, the true superposition for SMNIST, the
motion-planning solve for BlindColorMatching) play the twin to the end. The actions it took are the
plan, and the observations it saw are the predicted observations, so on the maze its Maze MSE is 0.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from pomdp_plan_bench.agents.random_agent import _no_checkpoint
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.experts.base import make_expert
from pomdp_plan_bench.scoring.protocol import Plan, Privileged, TaskSpec


class OracleAgent:
    """Plans by running the task's oracle hook on a twin env rebuilt from the privileged channel."""

    def __init__(self, task: TaskSpec) -> None:
        from pomdp_plan_bench.scoring.tasks import task_for

        self.task = task
        module, _, name = task_for(task.env_id).oracle.partition(":")
        self._hook = getattr(importlib.import_module(module), name)
        self._twin: gymnasium.Env | None = None
        self._twin_kwargs: dict | None = None

    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        raise AgentError("agent 'oracle' needs the privileged channel; the harness gives it to reference agents only.")

    def plan_privileged(self, context: Context, observation: Any, goal: Any | None, privileged: Privileged) -> Plan:
        env = self._twin_for(privileged)
        obs, info = env.reset(seed=privileged.seed)
        return self._hook(env, obs, info, context, self.task.horizon, privileged.seed)

    def _twin_for(self, privileged: Privileged) -> gymnasium.Env:
        # One twin per agent (made lazily, kept across episodes): making a pybullet scene is slow.
        if self._twin is None or self._twin_kwargs != privileged.env_kwargs:
            if self._twin is not None:
                self._twin.close()
            self._twin = gymnasium.make(privileged.env_id, **privileged.env_kwargs)
            self._twin_kwargs = dict(privileged.env_kwargs)
        return self._twin


def expert_rollout(env: gymnasium.Env, obs: Any, info: dict, context: Context, horizon: int, seed: int) -> Plan:
    """The default oracle hook: the env's scripted expert plays the twin (just reset with the
    episode's seed, giving `obs`, `info`) to the end; closed loop, it first replays the steps already played."""
    if len(context) != len(info["context"]):
        # Closed loop: the twin must first replay the steps already played (in the context tail).
        for action in np.asarray(context.actions)[len(info["context"]) :]:
            obs, _, terminated, truncated, info = env.step(_as_action(action, env.action_space))
    expert = make_expert(env)
    expert.reset(env, seed=seed)
    actions, seen = [], []
    for _ in range(horizon):
        action = expert.act(obs, info)
        seen.append(obs)
        actions.append(np.asarray(action))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return Plan(actions=np.stack(actions).astype(_action_dtype(env.action_space)), observations=_stack(seen))


def replay_expert_tail(env: gymnasium.Env, obs: Any, info: dict, context: Context, horizon: int, seed: int) -> Plan:
    """The BlindColorMatching oracle hook: the tail of the expert run the env's plan-mode reset replayed.

    That env runs its expert to the end at reset and replays the first T - horizon steps as
    the context; the expert bound mid-episode would start exploring afresh, so the oracle's
    plan is the rest of that same run (it solves the episode by construction).
    """
    bcm: Any = env.unwrapped  # a BlindColorMatchingEnv
    actions = bcm.expert_actions()  # (T, 8)
    start = len(context)
    tail = np.asarray(actions[start : start + horizon], dtype=_action_dtype(env.action_space))
    if len(tail) == 0:
        raise AgentError(f"agent 'oracle': the expert run of this episode ends inside the context (step {start}).")
    return Plan(actions=tail)


def _as_action(action: np.ndarray, space: gymnasium.Space) -> Any:
    return np.int64(action) if isinstance(space, gymnasium.spaces.Discrete) else np.asarray(action, dtype=space.dtype)


def _action_dtype(space: gymnasium.Space) -> np.dtype:
    return np.dtype(np.int64) if isinstance(space, gymnasium.spaces.Discrete) else np.dtype(space.dtype)


def _stack(observations: list) -> Any:
    if isinstance(observations[0], dict):
        return {k: np.stack([np.asarray(o[k]) for o in observations]) for k in observations[0]}
    return np.stack([np.asarray(o) for o in observations])


def make(task: TaskSpec, checkpoint: Path | None, seed: int) -> OracleAgent:
    """Factory (see pomdp_plan_bench.scoring.protocol.AgentFactory); takes no checkpoint."""
    _no_checkpoint("oracle", checkpoint)
    return OracleAgent(task)
