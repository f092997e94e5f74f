"""The records a scoring run produces, and their JSON form (written atomically, with a digest).

Each result file carries ``digest``: the sha256 of its canonical JSON (sorted keys, no spaces)
without the ``digest`` and ``signature`` fields, so it covers the metrics, every per-episode value,
the env spec and kwargs, the protocol and the package version. With ``POMDP_BENCH_RESULT_KEY`` (or
a file named by ``POMDP_BENCH_RESULT_KEY_FILE``) set, ``signature`` is an HMAC-SHA256 of the same
bytes under that key: a digest shows an edit made without recomputing it, a signature also one made
by someone without the key. With the key set, a file without a valid signature is refused before
anything else of it is read, whatever its schema.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pomdp_plan_bench.errors import DataSourceError, TamperedResult
from pomdp_plan_bench.fileio import atomic_write_text

SCHEMA = "pomdp-plan-bench/score/v2"
KEY_ENV = "POMDP_BENCH_RESULT_KEY"
KEY_FILE_ENV = "POMDP_BENCH_RESULT_KEY_FILE"  # a file holding the key (keep it unreadable by agents)


def result_key() -> str | None:
    """The signing key: $POMDP_BENCH_RESULT_KEY, else the first line of $POMDP_BENCH_RESULT_KEY_FILE."""
    key = os.environ.get(KEY_ENV)
    if key:
        return key
    path = os.environ.get(KEY_FILE_ENV)
    if not path:
        return None
    try:
        key = Path(path).read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as e:
        raise DataSourceError(
            f"${KEY_FILE_ENV}={path}: cannot read the result key ({getattr(e, 'strerror', None) or e}); "
            f"name a readable file that holds it, or unset {KEY_FILE_ENV}."
        ) from None
    if not key:
        raise DataSourceError(f"${KEY_FILE_ENV}={path} is empty; write the key into it, or unset {KEY_FILE_ENV}.")
    return key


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
    seed: int  # the env reset seed (test map / configuration index); -1 in a secret-seed run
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
    episode_seeds: list[int] | None  # None in a secret-seed run (the seeds stay secret)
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
    protocol: str = "public-test"  # "public-test" (seeds 0..n-1) or "secret" (--secret-seed)
    secret_sha256: str | None = None  # sha256 of the secret, so its owner can show which one was used
    env_import: str | None = None  # the id as given ("module:EnvId" for a plug-in), to re-resolve it
    task_title: str = ""  # the leaderboard section of the task family
    metric_labels: dict[str, str] = field(default_factory=dict)  # name -> column header
    limits: dict[str, Any] = field(default_factory=dict)  # the agent's time and memory limits

    def to_dict(self) -> dict:
        """The JSON form, with its digest (and signature, with POMDP_BENCH_RESULT_KEY set)."""
        return seal(_finite(asdict(self)))

    def write(self, path: str | Path) -> Path:
        """Write the JSON to `path` atomically (temporary file in the same folder, then rename)."""
        path = Path(path)
        if path.is_dir():
            raise DataSourceError(f"--out {path} is a directory; name a file, e.g. {path / 'result.json'}.")
        path.parent.mkdir(parents=True, exist_ok=True)
        return atomic_write_text(path, json.dumps(self.to_dict(), indent=2) + "\n")


def _canonical(data: dict) -> bytes:
    body = {k: v for k, v in data.items() if k not in ("digest", "signature")}
    try:
        return json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()
    except (ValueError, TypeError, RecursionError) as e:  # NaN, odd keys: never written by `score`
        raise TamperedResult(f"a result holds values `pomdp-bench score` never writes ({str(e)[:100]}).") from None


def seal(data: dict) -> dict:
    """`data` with its digest and, where POMDP_BENCH_RESULT_KEY is set, its signature."""
    data = {k: v for k, v in data.items() if k not in ("digest", "signature")}
    raw = _canonical(data)
    data["digest"] = hashlib.sha256(raw).hexdigest()
    key = result_key()
    if key:
        data["signature"] = hmac.new(key.encode(), raw, hashlib.sha256).hexdigest()
    return data


def check_seal(data: dict, path: str | Path) -> None:
    """Raise TamperedResult if a result's signature (with the key set) or its digest is wrong."""
    raw = _canonical(data)
    check_signature(data, path)
    if data.get("digest") != hashlib.sha256(raw).hexdigest():
        raise TamperedResult(
            f"result file {path} was edited after `pomdp-bench score` wrote it (its digest does not "
            f"match its contents); score the agent again instead of editing the file."
        )


def check_signature(data: dict, path: str | Path) -> None:
    """With a key set: TamperedResult unless `data` carries a valid signature under it."""
    key = result_key()
    if key:
        raw = _canonical(data)
        want = hmac.new(key.encode(), raw, hashlib.sha256).hexdigest()
        if not isinstance(data.get("signature"), str) or not hmac.compare_digest(data["signature"], want):
            raise TamperedResult(
                f"result file {path} is not signed with this leaderboard's {KEY_ENV}; only results "
                f"scored with the key set are accepted."
            )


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
    """Read a result JSON written by `pomdp-bench score`; raise DataSourceError if it is not one (a
    schema other than `SCHEMA` included) and TamperedResult if its digest shows an edit."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise DataSourceError(
            f"result file {path} does not exist; write one with `pomdp-bench score ENV --agent A --out {path}`."
        ) from None
    except (json.JSONDecodeError, RecursionError, UnicodeDecodeError) as e:
        raise DataSourceError(
            f"result file {path} is not JSON ({e}); expected the output of `pomdp-bench score`."
        ) from None
    if isinstance(data, dict):
        check_signature(data, path)  # with a key set, nothing unsigned is read further, whatever its schema
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        found = data.get("schema") if isinstance(data, dict) else None
        raise DataSourceError(
            f"result file {path} has schema {found!r}, expected {SCHEMA!r}; it was not written by this "
            f"version of `pomdp-bench score`: score the agent again with `pomdp-bench score ENV --agent A --out {path}`."
        )
    check_seal(data, path)
    return data
