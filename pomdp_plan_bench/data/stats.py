"""Normalization statistics of a dataset: per-dimension mean/std of flattened observations, action stats.

Shards accumulate exact sums (float64) that are merged in shard order, so the statistics are the
same whatever the number of workers. They are stored in the dataset's metadata.json under
`pomdp_plan_bench.normalization` and read back with `pomdp_plan_bench.data.load_stats`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from pomdp_plan_bench.data.episodes import Episode
from pomdp_plan_bench.data.flat import flatten_observations


@dataclass
class RunningSums:
    """Exact sums from which mean/std/min/max follow; mergeable across shards."""

    count: int
    total: np.ndarray  # (D,) float64
    total_sq: np.ndarray  # (D,) float64
    low: np.ndarray  # (D,) float64
    high: np.ndarray  # (D,) float64

    @classmethod
    def of(cls, x: np.ndarray) -> RunningSums:
        x = np.asarray(x, dtype=np.float64).reshape(len(x), -1)
        return cls(len(x), x.sum(0), (x * x).sum(0), x.min(0, initial=np.inf), x.max(0, initial=-np.inf))

    def merge(self, other: RunningSums) -> RunningSums:
        return RunningSums(
            self.count + other.count,
            self.total + other.total,
            self.total_sq + other.total_sq,
            np.minimum(self.low, other.low),
            np.maximum(self.high, other.high),
        )

    def to_json(self) -> dict:
        return {
            "count": self.count,
            "total": self.total.tolist(),
            "total_sq": self.total_sq.tolist(),
            "low": self.low.tolist(),
            "high": self.high.tolist(),
        }

    @classmethod
    def from_json(cls, d: dict) -> RunningSums:
        return cls(int(d["count"]), *(np.asarray(d[k], dtype=np.float64) for k in ("total", "total_sq", "low", "high")))

    def summary(self) -> dict:
        mean = self.total / max(self.count, 1)
        var = np.maximum(self.total_sq / max(self.count, 1) - mean * mean, 0.0)
        return {
            "count": self.count,
            "mean": mean.tolist(),
            "std": np.sqrt(var).tolist(),
            "min": self.low.tolist(),
            "max": self.high.tolist(),
        }


@dataclass
class ShardStats:
    """What one shard contributes: observation sums, and action sums or counts."""

    obs: RunningSums
    actions: RunningSums | None  # Box actions
    action_counts: np.ndarray | None  # (n,) int64 for Discrete actions

    @classmethod
    def of_episodes(cls, episodes: list[Episode], obs_space: gym.Space, action_space: gym.Space) -> ShardStats:
        obs = [RunningSums.of(flatten_observations(e.observations, obs_space)) for e in episodes]
        acc = obs[0]
        for o in obs[1:]:
            acc = acc.merge(o)
        if isinstance(action_space, gym.spaces.Discrete):
            counts = np.zeros(int(action_space.n), dtype=np.int64)
            for e in episodes:
                counts += np.bincount(
                    np.asarray(e.actions, dtype=np.int64) - int(action_space.start), minlength=int(action_space.n)
                )[: int(action_space.n)]
            return cls(acc, None, counts)
        acts = [RunningSums.of(np.asarray(e.actions)) for e in episodes]
        a = acts[0]
        for x in acts[1:]:
            a = a.merge(x)
        return cls(acc, a, None)

    def merge(self, other: ShardStats) -> ShardStats:
        return ShardStats(
            self.obs.merge(other.obs),
            None if self.actions is None else self.actions.merge(other.actions),  # type: ignore[arg-type]
            None if self.action_counts is None else self.action_counts + other.action_counts,
        )

    def to_json(self) -> dict:
        return {
            "obs": self.obs.to_json(),
            "actions": None if self.actions is None else self.actions.to_json(),
            "action_counts": None if self.action_counts is None else self.action_counts.tolist(),
        }

    @classmethod
    def from_json(cls, d: dict) -> ShardStats:
        return cls(
            RunningSums.from_json(d["obs"]),
            None if d["actions"] is None else RunningSums.from_json(d["actions"]),
            None if d["action_counts"] is None else np.asarray(d["action_counts"], dtype=np.int64),
        )

    def summary(self) -> dict:
        """The JSON stored with the dataset."""
        out = {"layout": "observations flattened, Dict keys in sorted order", "observations": self.obs.summary()}
        if self.action_counts is not None:
            total = int(self.action_counts.sum())
            out["actions"] = {
                "kind": "discrete",
                "counts": self.action_counts.tolist(),
                "frequency": (self.action_counts / max(total, 1)).tolist(),
            }
        else:
            out["actions"] = {"kind": "box", **self.actions.summary()}  # type: ignore[union-attr]
        return out


@dataclass(frozen=True)
class NormalizationStats:
    """Per-dimension statistics of a dataset, as the API hands them out."""

    obs_mean: np.ndarray  # (D,) float32
    obs_std: np.ndarray  # (D,) float32
    obs_min: np.ndarray  # (D,) float32
    obs_max: np.ndarray  # (D,) float32
    action_mean: np.ndarray | None  # (A,) float32 for Box actions
    action_std: np.ndarray | None
    action_frequency: np.ndarray | None  # (n,) float64 for Discrete actions

    @classmethod
    def from_summary(cls, d: dict) -> NormalizationStats:
        o, a = d["observations"], d["actions"]

        def f32(v: Any) -> np.ndarray:
            return np.asarray(v, dtype=np.float32)

        if a["kind"] == "discrete":
            return cls(
                f32(o["mean"]), f32(o["std"]), f32(o["min"]), f32(o["max"]), None, None, np.asarray(a["frequency"])
            )
        return cls(f32(o["mean"]), f32(o["std"]), f32(o["min"]), f32(o["max"]), f32(a["mean"]), f32(a["std"]), None)

    def normalize(self, flat_obs: np.ndarray, eps: float = 1e-6) -> np.ndarray:
        """(..., D) flat observations -> zero mean, unit std per dimension (constant dims stay 0)."""
        return (flat_obs - self.obs_mean) / np.maximum(self.obs_std, eps)
