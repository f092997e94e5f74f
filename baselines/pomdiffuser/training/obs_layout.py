"""How an observation is flattened into a model's D-vector, and which of its columns form the goal."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from pomdp_plan_bench.data.flat import obs_keys
from pomdp_plan_bench.errors import InvalidTrainConfig

GOAL_KEY = "goal"


def _shape(space: gym.Space) -> tuple[int, ...]:
    """The shape of one observation (sub)space; a flat layout needs a fixed one (not a Text or Graph space)."""
    if space.shape is None:
        raise InvalidTrainConfig(f"the observation space {space} has no fixed shape, which a flat observation needs.")
    return tuple(space.shape)


@dataclass(frozen=True)
class ObsLayout:
    """How a (Dict) observation is flattened into the model's D-vector, and where the goal comes from.

    keys/shapes: the Dict keys in sorted order with their shapes ([None] and one shape for a Box).
    goal: the window goal mode; goal_columns: the columns of the flat observation that form the goal
    vector a planner is conditioned on (the goal key for "dataset", every other key for "hindsight").
    """

    keys: tuple[str | None, ...]
    shapes: tuple[tuple[int, ...], ...]
    goal: str

    @classmethod
    def of(cls, space: gym.Space, goal: str) -> ObsLayout:
        keys = tuple(obs_keys(space))
        parts = [space.spaces[k] for k in keys if k is not None] if isinstance(space, gym.spaces.Dict) else [space]
        shapes = tuple(_shape(part) for part in parts)
        if goal == "dataset" and GOAL_KEY not in keys:
            raise InvalidTrainConfig(
                f"[data] goal = 'dataset' but the observations have no {GOAL_KEY!r} key (keys: {list(keys)}); "
                "use goal = 'hindsight' or 'none'."
            )
        return cls(keys, shapes, goal)

    def widths(self) -> list[int]:
        return [int(np.prod(s, dtype=int)) for s in self.shapes]

    @property
    def obs_dim(self) -> int:
        return int(sum(self.widths()))

    def columns(self, key: str | None) -> np.ndarray:
        """Columns of `key` inside the flat observation."""
        starts = np.concatenate([[0], np.cumsum(self.widths())])
        i = self.keys.index(key)
        return np.arange(starts[i], starts[i + 1])

    @property
    def goal_columns(self) -> np.ndarray:
        if self.goal == "none":
            return np.zeros(0, dtype=int)
        if self.goal == "dataset":
            return self.columns(GOAL_KEY)
        return np.concatenate([self.columns(k) for k in self.keys if k != GOAL_KEY])

    @property
    def static_columns(self) -> tuple[int, ...]:
        """Columns fixed until the goal is reached, which a plan copies: the goal key's (the env's goal view), if any."""
        return tuple(int(c) for c in self.columns(GOAL_KEY)) if GOAL_KEY in self.keys else ()

    @property
    def reached_goal_columns(self) -> tuple[int, ...]:
        """Columns that equal the goal vector once the goal is reached (the maze's `view`), or () if none do.

        With "dataset" goals the goal is the observation seen on the goal cell without its goal key
        (the env's goal view is the view there), so the non-goal keys hold it at the plan's end.
        """
        if self.goal != "dataset":
            return ()
        cols = np.concatenate([self.columns(k) for k in self.keys if k != GOAL_KEY] or [np.zeros(0, int)])
        return tuple(int(c) for c in cols) if len(cols) == self.goal_dim else ()

    @property
    def goal_dim(self) -> int:
        return len(self.goal_columns)

    def flatten(self, observations: object) -> np.ndarray:
        """(N, ...) observations (a dict of them for a Dict space) -> (N, D) float32, the dataset's layout."""
        if self.keys == (None,):
            arr = np.asarray(observations)
            return arr.reshape(len(arr), -1).astype(np.float32)
        parts = [np.asarray(observations[k]).reshape(len(observations[k]), -1) for k in self.keys]  # type: ignore[index]
        return np.concatenate(parts, axis=1).astype(np.float32)

    def unflatten(self, flat: np.ndarray) -> object:
        """(N, D) -> the observation structure with a leading N axis (a dict for a Dict space)."""
        if self.keys == (None,):
            return flat.reshape(len(flat), *self.shapes[0])
        return {k: flat[:, self.columns(k)].reshape(len(flat), *s) for k, s in zip(self.keys, self.shapes)}

    def goal_vector(self, goal_observation: object) -> np.ndarray:
        """The goal a planner is conditioned on, from the env's goal observation (the maze's `goal` view).

        "dataset": the goal key's value; "hindsight": the env goal is what the agent will see at the
        goal, i.e. the non-goal keys of the goal cell's observation (for the maze: a view).
        """
        g = np.asarray(goal_observation, dtype=np.float32).reshape(-1)
        if len(g) != self.goal_dim:
            raise InvalidTrainConfig(
                f"goal of {len(g)} values, but the model was trained on {self.goal} goals of {self.goal_dim}."
            )
        return g

    def to_dict(self) -> dict:
        return {"keys": list(self.keys), "shapes": [list(s) for s in self.shapes], "goal": self.goal}

    @classmethod
    def from_dict(cls, d: dict) -> ObsLayout:
        return cls(tuple(d["keys"]), tuple(tuple(s) for s in d["shapes"]), d["goal"])
