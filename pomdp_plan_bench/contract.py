"""The one contract every env of the suite follows: the `mode` kwarg and the burn-in `Context`.

* ``mode="plan"`` (the default) is the paper's planning task: ``reset`` runs the env's expert for a
  burn-in of ``L`` steps and returns them as ``info["context"]`` (a :class:`Context`); the observation
  ``reset`` returns is the one *after* the last context action. The agent then plays its plan, one
  action per ``step``, open-loop or not as it likes.
* ``mode="explore"`` starts at the beginning of an episode with no context, for online RL and for
  data collection by the experts.

Context layout (the same as a Minari episode, cut before its last observation):
``observations[t]`` is o_t and ``actions[t]`` is the action taken at o_t, for t = 0..L-1.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from pomdp_plan_bench.errors import InvalidEnvArgument

Mode = Literal["plan", "explore"]
MODES: tuple[str, ...] = ("plan", "explore")


def check_mode(env_name: str, mode: str) -> Mode:
    """Return `mode` if it is one of MODES, else raise InvalidEnvArgument."""
    if mode not in MODES:
        raise InvalidEnvArgument(
            f"{env_name}: mode={mode!r} is not one of {MODES}; use mode='plan' (the task) or mode='explore' (collection, online RL)."
        )
    return mode  # type: ignore[return-value]


@dataclass(frozen=True)
class Context:
    """The burn-in history handed to a planner.

    observations: the observation structure of the env with a leading time axis: a dict of
        (L, ...) arrays for a Dict observation space, else one (L, ...) array.
    actions: (L, ...) the action taken after each observation.
    """

    observations: Any
    actions: np.ndarray

    def __len__(self) -> int:
        return int(len(self.actions))

    def __eq__(self, other: object) -> bool:
        # Element-wise array equality, so gymnasium's data_equivalence and `==` work on infos.
        if not isinstance(other, Context):
            return NotImplemented
        return _equal(self.observations, other.observations) and _equal(self.actions, other.actions)

    __hash__ = None  # type: ignore[assignment]  # holds mutable arrays


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    return np.array_equal(np.asarray(a), np.asarray(b))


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
