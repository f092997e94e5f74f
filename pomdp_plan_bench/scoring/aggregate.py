"""Aggregation: per-episode metric values -> one MetricSummary per metric (the harness and the
leaderboard use the same function, so a result file can be checked against its own episodes)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from pomdp_plan_bench.scoring.results import MetricSummary
from pomdp_plan_bench.scoring.tasks import MetricDef


def summarize(episode_metrics: Iterable[Mapping[str, float]], metrics: Iterable[MetricDef]) -> dict[str, MetricSummary]:
    """Mean and standard error of each metric over the episodes that define it; an optional metric
    no episode defines is left out."""
    rows = list(episode_metrics)
    out = {}
    for m in metrics:
        values = [r[m.name] for r in rows if m.name in r]
        if values or not m.optional:
            out[m.name] = MetricSummary.of(values)
    return out
