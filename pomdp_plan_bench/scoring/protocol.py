"""The agent protocol: what a planner is given, what it returns, and how it is built.

A planner sees exactly three things per planning call: the burn-in :class:`Context`, the current
observation and the goal (``obs["goal"]`` for the mazes, ``None`` for tasks without one). It never
gets the env object, its ``info`` dict or its hidden state; every array it gets is a read-only copy.
It answers with a :class:`Plan`. See docs/agent_protocol.md for a worked example.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import gymnasium
import numpy as np

from pomdp_plan_bench.contract import Context


@dataclass(frozen=True)
class Plan:
    """An open-loop plan.

    actions: (H, *action_shape) the actions to play, one per ``env.step``; integer dtype for a
        Discrete action space, floating dtype for a Box one.
    observations: optional, the observations the agent expects to see, with the structure of the
        observation space and a leading axis H (a dict of (H, ...) arrays for a Dict space, which
        may hold only some of the keys). ``observations[k]`` is the observation at which
        ``actions[k]`` is taken, so ``observations[0]`` is the current one (the convention of
        ``WindowBatch.plan_obs``). Only the mazes score it (Maze MSE, on the "view" key).
    """

    actions: np.ndarray  # (H, ...)
    observations: Any = None  # (H, ...) or dict of (H, ...) or None

    def __len__(self) -> int:
        return len(self.actions)


@dataclass(frozen=True)
class TaskSpec:
    """What an agent factory learns about the task it will be scored on (no env object)."""

    env_id: str  # e.g. "MemoryMaze2D-9x9-v0"
    env_spec: gymnasium.envs.registration.EnvSpec  # the registered spec (kwargs included)
    observation_space: gymnasium.Space
    action_space: gymnasium.Space
    horizon: int  # the number of plan steps the env allows before it truncates
    has_goal: bool  # True where `plan` is given a goal (the mazes)


@dataclass(frozen=True)
class Privileged:
    """The privileged channel: hidden state that only the built-in reference agents may read.

    The harness fills it only for an agent resolved from a reference name (``oracle``); an agent
    given as ``module:factory`` never gets it, whatever methods it defines.
    """

    env_id: str
    env_kwargs: dict  # the kwargs the scoring env was made with (split="test", mode="plan", ...)
    seed: int  # the `reset` seed of this episode, so an oracle can rebuild a twin of the env
    state: dict = field(default_factory=dict)  # a copy of info["state"] (made with expose_state=True)


@runtime_checkable
class Agent(Protocol):
    """A planner. `reset` is optional; the harness calls it, if defined, before every episode."""

    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        """Return the plan for the episode's current observation."""


class PrivilegedAgent(Agent, Protocol):
    """A reference agent that opted into the privileged channel (see :class:`Privileged`)."""

    def plan_privileged(self, context: Context, observation: Any, goal: Any | None,
                        privileged: Privileged) -> Plan:
        """Return the plan, reading the hidden state in `privileged`."""


# The factory signature behind a "module:factory" agent string:
#     factory(task: TaskSpec, checkpoint: Path | None, seed: int) -> Agent
# It is called once per worker process; `seed` is the run's --seed. An agent whose plans are random
# should reseed in `reset(seed)`, which gets a per-episode seed, so that --workers N gives the same
# numbers as --workers 1.
AgentFactory = Callable[[TaskSpec, "Path | None", int], Agent]


def readonly_copy(value: Any) -> Any:
    """A deep copy of arrays / dicts of arrays / Context, every array marked read-only."""
    if value is None:
        return None
    if isinstance(value, Context):
        return Context(observations=readonly_copy(value.observations), actions=readonly_copy(value.actions))
    if isinstance(value, dict):
        return {k: readonly_copy(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return type(value)(readonly_copy(v) for v in value)
    if isinstance(value, np.ndarray) or np.isscalar(value):
        arr = np.array(value, copy=True)
        arr.setflags(write=False)
        return arr
    raise TypeError(f"cannot hand a {type(value).__name__} to an agent; expected arrays, dicts of arrays or a Context")
