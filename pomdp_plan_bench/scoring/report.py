"""The terminal summary of a scoring run."""

from __future__ import annotations

from collections import Counter

from pomdp_plan_bench.scoring.results import ScoreResult


def format_table(result: ScoreResult) -> str:
    """A plain-text table of a result's metrics, then the failures by reason."""
    protocol = "" if result.protocol == "public-test" else f", {result.protocol} seeds"
    lines = [f"{result.agent} on {result.env_id} ({len(result.episodes)} episodes{protocol}, {result.failed} failed)"]
    lines.append(f"{'metric':<16}{'mean':>12}{'stderr':>12}{'n':>6}")
    for name, s in result.metrics.items():
        lines.append(f"{name:<16}{s.mean:>12.4f}{s.stderr:>12.4f}{s.n:>6}")
    if result.normalized_score is not None:
        lines.append(f"normalized score ({result.primary_metric}): {result.normalized_score:.1f}")
    failures = [r for r in result.episodes if r.status != "ok"]
    if failures:
        first = failures[0]
        lines.append(f"first failure (episode {first.index}): {first.reason}")
    return "\n".join(lines)


def failure_summary(result: ScoreResult) -> str:
    """One line per kind of failure: how many episodes, and the first reason of that kind."""
    failures = [r for r in result.episodes if r.status != "ok"]
    kinds: Counter[str] = Counter()
    first: dict[str, str] = {}
    for r in failures:
        key = _kind(r.reason)
        kinds[key] += 1
        first.setdefault(key, r.reason)
    lines = [f"{len(failures)} of {len(result.episodes)} episodes failed (scored as the worst value):"]
    lines += [f"  {n} x {first[k]}" for k, n in kinds.most_common()]
    return "\n".join(lines)


def _kind(reason: str) -> str:
    for word in ("time limit", "exited", "killed by signal", "raised", "protocol", "shape", "dtype", "refused"):
        if word in reason:
            return word
    return reason[:60]
