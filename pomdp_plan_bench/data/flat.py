"""Flattening observations to vectors, the layout the sampler and the normalization statistics share.

A Dict observation's keys are concatenated in sorted key order, each flattened (the layout the
`WindowBatch` docstring promises); a Box observation is flattened as it is.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


def obs_keys(space: gym.Space, exclude: tuple[str, ...] = ()) -> list[str | None]:
    """The keys a flat observation is made of, in order ([None] for a non-Dict space)."""
    if isinstance(space, gym.spaces.Dict):
        return [k for k in sorted(space.spaces) if k not in exclude]
    return [None]


def common_dtype(space: gym.Space, keys: list[str | None] | None = None) -> np.dtype:
    """The dtype that holds every flattened key without loss: uint8 stays uint8 (4x less memory)."""
    keys = obs_keys(space) if keys is None else keys
    if isinstance(space, gym.spaces.Dict):
        dtypes = [np.dtype(space.spaces[k].dtype) for k in keys if k is not None]
    else:
        dtypes = [np.dtype(space.dtype)]
    return np.dtype(np.uint8) if all(d == np.uint8 for d in dtypes) else np.dtype(np.float32)


def flatten_observations(
    observations: Any, space: gym.Space, keys: list[str | None] | None = None, dtype: np.dtype | None = None
) -> np.ndarray:
    """(N, ...) observations (or a dict of them) -> (N, D) array of `dtype` (common_dtype by default)."""
    keys = obs_keys(space) if keys is None else keys
    dtype = common_dtype(space, keys) if dtype is None else dtype
    if isinstance(space, gym.spaces.Dict):
        parts = [np.asarray(observations[k]).reshape(len(observations[k]), -1) for k in keys]
        if not parts:
            return np.zeros((0, 0), dtype=dtype)
        return np.concatenate(parts, axis=1).astype(dtype, copy=False)
    arr = np.asarray(observations)
    return arr.reshape(len(arr), -1).astype(dtype, copy=False)
