"""The record the context/plan window sampler yields, and what the baselines train on."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WindowBatch:
    """A batch of B windows cut from dataset episodes: L context steps, then H plan steps.

    Observations are flattened to vectors (a Dict observation's keys concatenated in sorted key
    order, each flattened). Actions keep the action space's kind: int64 indices for a Discrete
    space, float32 vectors for a Box space.
    """

    context_obs: np.ndarray  # (B, L, D) float32; zeros where ~mask (left padding)
    context_actions: np.ndarray  # (B, L) int64 or (B, L, A) float32; zeros where ~mask
    plan_obs: np.ndarray  # (B, H, D) float32: the observations o_{t}..o_{t+H-1} after the context
    plan_actions: np.ndarray  # (B, H) int64 or (B, H, A) float32: the actions taken at plan_obs
    goal: np.ndarray  # (B, G) float32: the goal observation (G = 0 for tasks without a goal)
    mask: np.ndarray  # (B, L) bool: True where the context step is real, False where padded
    # (B, H) bool: False where a plan action is undefined (after the goal is reached, with the
    # sampler's stop_at_goal); None = every plan action is real
    plan_mask: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.context_obs.shape[0])
