"""The one flat-vector layout of observations: what `offline_arrays` writes and library policies are scored on.

A policy trained outside the suite on vectors (d3rlpy on `offline_arrays`, a TorchScript module, an
SB3 model on a flattened env) sees each observation as one float32 vector:

* **key order**: a `Dict` observation's keys in **sorted** order (``goal`` then ``view`` for a maze),
  each flattened row-major (a maze view: cell (0, 0) RGB, cell (0, 1) RGB, ...). This is the order
  of Gymnasium's `Dict` space and of `gymnasium.spaces.flatten`; it is *not* the order of the keys
  in the observation dicts an env returns (a maze's lists ``view`` first), so never flatten with
  ``obs.values()``.
* **scale**, by layout: ``"flat_float"`` (the default) maps every uint8 key to [0, 1]
  (``value * float32(1 / 255)``, exactly as a maze's ``obs_format="flat_float"`` does) and leaves
  every other key's values as they are; ``"flat"`` keeps the raw values (0..255 for a uint8 key).

A maze view of 3x3 cells is 27 values, so a maze observation is a (54,) vector: goal[0:27],
view[27:54].
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from pomdp_plan_bench.errors import InvalidArgument

LAYOUTS: tuple[str, ...] = ("flat_float", "flat")
_UNIT = np.float32(1 / 255)  # the maze's own flat_float factor, so both give the same float32 bits


def check_layout(layout: Any) -> str:
    """`layout` if it is one of LAYOUTS, else InvalidArgument naming them."""
    if not isinstance(layout, str) or layout not in LAYOUTS:
        raise InvalidArgument(f"flat layout {layout!r} is not one of {LAYOUTS}; 'flat_float' scales uint8 to [0, 1].")
    return layout


def flat_keys(space: gym.Space, exclude: tuple[str, ...] = ()) -> list[str | None]:
    """The keys a flat observation is made of, in order ([None] for a non-Dict space)."""
    if isinstance(space, gym.spaces.Dict):
        return [k for k in sorted(space.spaces) if k not in exclude]
    return [None]


def flat_size(space: gym.Space, exclude: tuple[str, ...] = ()) -> int:
    """D, the length of one flat observation of `space`."""
    parts = [_sub(space, k) for k in flat_keys(space, exclude)]
    return int(sum(int(np.prod(p.shape or ())) for p in parts))  # a Discrete key is one value


def _sub(space: gym.Space, key: str | None) -> gym.Space:
    return space.spaces[key] if isinstance(space, gym.spaces.Dict) and key is not None else space


def flat_vectors(
    observations: Any, space: gym.Space, layout: str = "flat_float", exclude: tuple[str, ...] = ()
) -> np.ndarray:
    """(N, ...) observations (a dict of such arrays for a `Dict` space) -> (N, D) float32 in `layout`."""
    check_layout(layout)
    parts = []
    for key in flat_keys(space, exclude):
        sub = _sub(space, key)
        values = np.asarray(observations[key] if key is not None else observations)
        flat = values.reshape(len(values), -1)
        if layout == "flat_float" and np.dtype(sub.dtype) == np.uint8:
            parts.append(flat.astype(np.float32) * _UNIT)
        else:
            parts.append(flat.astype(np.float32))
    if not parts:
        return np.zeros((0, 0), dtype=np.float32)
    return np.concatenate(parts, axis=1)


def flat_vector(observation: Any, space: gym.Space, layout: str = "flat_float") -> np.ndarray:
    """One observation -> its (D,) float32 vector in `layout`."""
    if isinstance(observation, dict):
        batch: Any = {key: np.asarray(value)[None] for key, value in observation.items()}
    else:
        batch = np.asarray(observation)[None]
    return flat_vectors(batch, space, layout)[0]
