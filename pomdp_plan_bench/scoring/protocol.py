"""The agent protocol: what a planner is given, what it returns, and how it is built.

A planner sees exactly three things per planning call: the burn-in :class:`Context`, the current
observation and the goal (``obs["goal"]`` for the mazes, ``None`` for tasks without one). It runs in
its own process (``scoring.agent_process``) and never gets the env object, its ``info`` dict, its
hidden state or the registry; every array it gets is a read-only copy. It answers with a
:class:`Plan`, which :func:`validate_plan` checks. See docs/agent_protocol.md for a worked example
and the message format.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import gymnasium
import numpy as np

# Plan is declared in contract.py, beside Context, because the envs' task specs read plans too;
# it is the protocol's answer type and is imported from here by agents.
from pomdp_plan_bench.contract import Context, Plan
from pomdp_plan_bench.errors import AgentError


@dataclass(frozen=True)
class TaskSpec:
    """What an agent factory learns about the task it will be scored on (no env object)."""

    env_id: str  # e.g. "MemoryMaze2D-9x9-v2"
    env_kwargs: dict  # a copy of the task's kwargs (registered + task overrides, e.g. {"size": 9}), never the live spec
    observation_space: gymnasium.Space
    action_space: gymnasium.Space
    horizon: int  # the number of plan steps the env allows before it truncates
    has_goal: bool  # True where `plan` is given a goal (the mazes)
    family: str = "generic"  # the task family ("maze", "smnist", "bcm", or a plug-in's name)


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

    def plan_privileged(self, context: Context, observation: Any, goal: Any | None, privileged: Privileged) -> Plan:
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


def validate_plan(plan: Any, task: TaskSpec, agent: str) -> Plan:
    """Return a copy of `plan` if it is a well-formed Plan for `task`; else raise AgentError saying what is wrong."""
    from pomdp_plan_bench.errors import AgentError

    where = f"agent {agent!r} on {task.env_id}"
    if not isinstance(plan, Plan):
        raise AgentError(f"{where}: plan() returned a {type(plan).__name__}, expected a pomdp_plan_bench.scoring.Plan.")
    actions = _as_array(plan.actions, f"{where}: plan actions")
    space = task.action_space
    want_shape = tuple(space.shape or ())
    if actions.ndim != 1 + len(want_shape) or tuple(actions.shape[1:]) != want_shape or len(actions) == 0:
        expected = "(H,)" if not want_shape else f"(H, {', '.join(map(str, want_shape))})"
        raise AgentError(
            f"{where}: plan actions have shape {actions.shape}, expected {expected} "
            f"with H >= 1 (H = {task.horizon} for the full horizon)."
        )
    if isinstance(space, gymnasium.spaces.Discrete):
        if not np.issubdtype(actions.dtype, np.integer):
            raise AgentError(
                f"{where}: plan actions have dtype {actions.dtype}, expected an integer dtype for {space}; "
                f"use np.asarray(actions, dtype=np.int64)."
            )
        low, high = int(space.start), int(space.start + space.n - 1)
        bad = (actions < low) | (actions > high)
        if bad.any():
            k = int(np.argmax(bad))
            raise AgentError(f"{where}: plan action {k} is {actions[k]}, outside {space} (expected {low}..{high}).")
    elif isinstance(space, gymnasium.spaces.Box):
        if not np.issubdtype(actions.dtype, np.floating):
            raise AgentError(
                f"{where}: plan actions have dtype {actions.dtype}, expected a floating dtype for {space}."
            )
        bad_steps = ~np.isfinite(actions).reshape(len(actions), -1).all(axis=1)
        if bad_steps.any():
            raise AgentError(
                f"{where}: plan action {int(np.argmax(bad_steps))} is NaN or infinite; every action must be finite."
            )
        out = ((actions < space.low) | (actions > space.high)).reshape(len(actions), -1).any(axis=1)
        if out.any():
            k = int(np.argmax(out))
            raise AgentError(
                f"{where}: plan action {k} = {actions[k]} lies outside the action space "
                f"[{space.low.min()}, {space.high.max()}]; clip it."
            )
    if plan.observations is not None:
        _validate_predicted(plan.observations, task, len(actions), where)
    # Copies: the harness scores the plan after the agent has run on, and must not see it change.
    predicted = plan.observations
    if predicted is not None:
        predicted = (
            {k: np.array(v) for k, v in predicted.items()} if isinstance(predicted, dict) else np.array(predicted)
        )
    return Plan(actions=np.array(actions), observations=predicted)


def _as_array(value: Any, what: str) -> np.ndarray:
    """`value` as an array of numbers; AgentError if it is ragged or holds anything else."""
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError, OverflowError) as e:
        raise AgentError(f"{what} are not a rectangular array of numbers ({e}).") from None
    if arr.dtype.kind not in "biuf":
        raise AgentError(f"{what} must be numbers, got dtype {arr.dtype}.")
    return arr


def _validate_predicted(observations: Any, task: TaskSpec, horizon: int, where: str) -> None:
    from pomdp_plan_bench.errors import AgentError

    space = task.observation_space
    pairs = []
    if isinstance(space, gymnasium.spaces.Dict):
        if not isinstance(observations, dict) or not observations:
            raise AgentError(
                f"{where}: plan observations must be a dict of (H, ...) arrays with keys from "
                f"{list(space.spaces)}, got {type(observations).__name__}."
            )
        for key, value in observations.items():
            if key not in space.spaces:
                raise AgentError(
                    f"{where}: plan observations have key {key!r}; the observation space has {list(space.spaces)}."
                )
            pairs.append((key, value, space.spaces[key]))
    else:
        pairs.append(("observations", observations, space))
    for key, value, sub in pairs:
        arr = _as_array(value, f"{where}: plan {key}")
        expected = (horizon, *(sub.shape or ()))
        if arr.shape != expected:
            raise AgentError(f"{where}: plan {key} have shape {arr.shape}, expected {expected} (one per plan action).")
        if not np.issubdtype(arr.dtype, np.number) or not np.isfinite(arr).all():
            raise AgentError(f"{where}: plan {key} must be finite numbers (dtype {arr.dtype}).")


def declared_replan_every(value: Any, agent: str) -> int | None:
    """What an agent's `replan_every` attribute declares (None: open loop); AgentError if it is not
    None or an int >= 1, since a silently ignored declaration would score a closed-loop agent open loop."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise AgentError(
            f"agent {agent!r} declares replan_every={value!r}; declare an int >= 1 (1: closed loop) "
            "or None (open loop)."
        )
    return int(value)
