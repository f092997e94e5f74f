"""A dataset as the flat per-step arrays offline-RL libraries take (d3rlpy's MDPDataset, CORL, D4RL).

    arrays = offline_arrays(load("memorymaze2d-9x9-mini"))
    d3rlpy.dataset.MDPDataset(arrays.observations, arrays.actions, arrays.rewards,
                              arrays.terminals, arrays.timeouts)

Step t of every episode, in episode order: the observation the action was taken at, the action, its
reward, and whether the episode terminated or was truncated (a timeout) after it. The hidden state
in the infos is left out: these are the agent's observations only.

The observations are in the suite's one flat layout (`pomdp_plan_bench.flat_layout`): a Dict's keys
in sorted order (goal, view), uint8 values scaled to [0, 1] (``layout="flat_float"``, the default;
``"flat"`` keeps 0..255). A policy trained on them is scored with ``--agent d3rlpy`` or
``--agent torchscript``, which hand it the scored env's observations in the same layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pomdp_plan_bench.errors import InvalidDataArgument
from pomdp_plan_bench.flat_layout import LAYOUTS, flat_keys, flat_vectors


@dataclass(frozen=True)
class OfflineArrays:
    """Every step of a dataset as flat arrays; N steps over E episodes."""

    observations: np.ndarray  # (N, D) float32: the observation each action was taken at
    actions: np.ndarray  # (N,) int64 for a Discrete action space, else (N, A) float32
    rewards: np.ndarray  # (N,) float32
    terminals: np.ndarray  # (N,) float32: 1.0 where the episode terminated after this step
    timeouts: np.ndarray  # (N,) float32: 1.0 where it was truncated after this step
    next_observations: np.ndarray  # (N, D) float32: the observation after this step
    episode_starts: np.ndarray  # (E + 1,) int64: episode e is steps episode_starts[e]:episode_starts[e+1]
    keys: tuple[str | None, ...]  # the Dict keys the observation columns are made of, in order

    def as_dict(self) -> dict[str, np.ndarray]:
        """The D4RL / CORL layout: observations, actions, rewards, next_observations, terminals, timeouts."""
        return {
            "observations": self.observations,
            "actions": self.actions,
            "rewards": self.rewards,
            "next_observations": self.next_observations,
            "terminals": self.terminals,
            "timeouts": self.timeouts,
        }


def offline_arrays(
    dataset: Any, episodes: int | None = None, exclude: tuple[str, ...] = (), layout: str = "flat_float"
) -> OfflineArrays:
    """The flat arrays of a `minari.MinariDataset` (its first `episodes` episodes; all by default).

    `exclude` drops Dict observation keys (e.g. ``("goal",)`` for a goal-free policy); `layout` is
    ``"flat_float"`` (uint8 keys scaled to [0, 1], the scored agents' default) or ``"flat"`` (raw).
    """
    if layout not in LAYOUTS:
        raise InvalidDataArgument(f"offline_arrays: layout={layout!r} is not one of {LAYOUTS}.")
    total = dataset.total_episodes
    if episodes is not None and (
        isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or not 1 <= episodes <= total
    ):
        raise InvalidDataArgument(
            f"offline_arrays: episodes={episodes!r} is not an int in [1, {total}]; "
            f"{dataset.spec.dataset_id} holds {total} episodes (None takes them all)."
        )
    space = dataset.observation_space
    keys = flat_keys(space, exclude)
    indices = list(range(total if episodes is None else int(episodes)))
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "next", "act", "rew", "term", "trunc")}
    for episode in dataset.iterate_episodes(indices):
        flat = flat_vectors(episode.observations, space, layout, exclude)  # (T+1, D)
        parts["obs"].append(flat[:-1])
        parts["next"].append(flat[1:])
        parts["act"].append(np.asarray(episode.actions))
        parts["rew"].append(np.asarray(episode.rewards, dtype=np.float32))
        parts["term"].append(np.asarray(episode.terminations, dtype=np.float32))
        parts["trunc"].append(np.asarray(episode.truncations, dtype=np.float32))
    lengths = [len(a) for a in parts["act"]]
    actions = np.concatenate(parts["act"])
    actions = actions.astype(np.int64) if actions.dtype.kind in "iu" else actions.astype(np.float32)
    return OfflineArrays(
        observations=np.concatenate(parts["obs"]),
        actions=actions,
        rewards=np.concatenate(parts["rew"]),
        terminals=np.concatenate(parts["term"]),
        timeouts=np.concatenate(parts["trunc"]),
        next_observations=np.concatenate(parts["next"]),
        episode_starts=np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
        keys=tuple(keys),
    )
