"""The records a scoring run produces, and their JSON form (written atomically)."""
from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pomdp_plan_bench.errors import DataSourceError

SCHEMA = "pomdp-plan-bench/score/v1"


@dataclass(frozen=True)
class MetricSummary:
    """Mean, standard error of the mean (std with ddof=1 over sqrt(n); 0 for n = 1) and n."""

    mean: float
    stderr: float
    n: int

    @staticmethod
    def of(values: list[float]) -> MetricSummary:
        arr = np.asarray(values, dtype=np.float64)
        if arr.size == 0:
            return MetricSummary(float("nan"), float("nan"), 0)
        stderr = float(arr.std(ddof=1) / math.sqrt(arr.size)) if arr.size > 1 else 0.0
        return MetricSummary(float(arr.mean()), stderr, int(arr.size))


@dataclass(frozen=True)
class EpisodeRecord:
    """One scored episode."""

    index: int  # position in the run, 0..n-1
    seed: int  # the env reset seed (test map / configuration index)
    status: str  # "ok" or "failed"
    metrics: dict[str, float]
    steps: int  # env steps executed
    reason: str = ""  # why the episode failed, empty when ok


@dataclass
class ScoreResult:
    """A whole scoring run: what was scored, by whom, the numbers, and where it ran."""

    env_id: str
    env_version: int | None
    env_kwargs: dict
    task: str
    primary_metric: str
    agent: str
    checkpoint: str | None
    checkpoint_sha256: str | None
    dataset_id: str | None
    seed: int
    episode_seeds: list[int]
    replan_every: int | None
    metrics: dict[str, MetricSummary]
    normalized_score: float | None
    episodes: list[EpisodeRecord]
    failed: int
    package_version: str
    wall_time_s: float
    hardware: dict[str, Any]
    schema: str = SCHEMA
    metric_directions: dict[str, bool] = field(default_factory=dict)  # name -> higher is better
    label: str | None = None  # the method's name on the leaderboard (default: the agent string)

    def to_dict(self) -> dict:
        return _finite(asdict(self))

    def write(self, path: str | Path) -> Path:
        """Write the JSON to `path` atomically (temporary file in the same folder, then rename)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        os.replace(tmp, path)
        return path


def _finite(value: Any) -> Any:
    """JSON has no NaN/inf: write them as null (they only occur for metrics with n = 0)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def load_result(path: str | Path) -> dict:
    """Read a result JSON written by `pomdp-bench score`; raise DataSourceError if it is not one."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise DataSourceError(f"result file {path} does not exist; write one with `pomdp-bench score ENV --agent A --out {path}`.") from None
    except json.JSONDecodeError as e:
        raise DataSourceError(f"result file {path} is not JSON ({e}); expected the output of `pomdp-bench score`.") from None
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        raise DataSourceError(f"result file {path} has schema {data.get('schema') if isinstance(data, dict) else None!r}, expected {SCHEMA!r}; it was not written by `pomdp-bench score`.")
    return data
