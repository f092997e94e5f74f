"""The results page's tables from score JSONs: each metric ± standard error, and paired differences.

    python docs/scripts/results_table.py runs/null-x0-6k-500.json runs/ssm-x0-6k-500.json --paired runs/null-x0-6k-500.json
    python docs/scripts/results_table.py runs/smnist-rnn-x0-500.json --paired smnist-memoryless-500.json

`docs/scripts/results_page.py` writes the results page's task tables with `markdown_table`, from
the `[[table]]` entries of `docs/scripts/claims.toml`.

Each row is one result file (its label, else its agent string). The columns are the task's
metrics: on a maze success, Return and Distance, Success read per episode (distance 0 at the end:
the episode ended on the goal), so files written before the Success metric existed give the same
figure; on any other task every metric the first file's episodes report (SMNIST: MSE, PSNR, pair
accuracy; Blind Color Matching: success, cubes placed, Return). With --paired, every row also gets
its difference in each metric to that file over the episodes both played (the same test seeds),
with the standard error of the per-episode differences. With --clusters K every standard error
also comes clustered over K groups of episodes (seed % K; the cluster-robust CR1 error), in
brackets: where episodes share a test configuration (Blind Color Matching's 32) the per-episode
error is optimistic.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from pomdp_plan_bench.scoring.results import MetricSummary


def mean_se(values: list[float]) -> tuple[float, float]:
    """Mean and standard error, as the score files' summaries compute them."""
    s = MetricSummary.of(values)
    return s.mean, s.stderr


MAZE_METRICS = ("success", "return", "distance")
MAZE_PAIRED = ("success", "return")
# (scale, format) per metric: success in percent (and its differences in points), the rest as stored
FORMATS: dict[str, tuple[float, str]] = {
    "success": (100.0, ".1f"),
    "return": (1.0, ".3f"),
    "distance": (1.0, ".3f"),
    "maze_mse": (1.0, ".4f"),
    "mse": (1.0, ".4f"),
    "psnr": (1.0, ".2f"),
    "pair_accuracy": (1.0, ".3f"),
    "placed": (1.0, ".2f"),
}
NAMES = {
    "success": "Success %",
    "return": "Return",
    "distance": "Distance",
    "mse": "MSE",
    "psnr": "PSNR dB",
    "pair_accuracy": "Pair acc.",
    "placed": "Cubes placed",
    "maze_mse": "Maze MSE",
}


def is_maze(result: dict) -> bool:
    return "distance" in result["episodes"][0]["metrics"]


def per_episode(result: dict, path: Path, by_seed: bool) -> dict[int, dict[str, float]]:
    """Each episode's metrics, keyed by its test seed (`by_seed`: pairing and clusters need it) or by
    its place in the file. A secret-seed run records seed -1 for every episode: no seed to key by."""
    seeds = [e["seed"] for e in result["episodes"]]
    if by_seed and len(set(seeds)) < len(seeds):
        raise SystemExit(
            f"results_table: {path} has {len(seeds)} episodes but {len(set(seeds))} distinct seeds (a secret-seed "
            "run records -1), so its episodes cannot be paired or clustered; drop --paired/--clusters for it."
        )
    out = {}
    for i, e in enumerate(result["episodes"]):
        m = dict(e["metrics"])
        if "distance" in m:
            m["success"] = float(m["distance"] == 0.0)
        out[e["seed"] if by_seed else i] = m
    return out


def cell(metric: str, mean: float, se: float, signed: bool = False) -> str:
    scale, fmt = FORMATS.get(metric, (1.0, ".4f"))
    return f"{mean * scale:{'+' if signed else ''}{fmt}} ± {se * scale:{fmt}}"


def read_result(path: Path) -> dict:
    """A score JSON, or exit with one line naming the file and what is wrong with it."""
    try:
        result = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SystemExit(
            f"results_table: cannot read {path} ({e}); pass score files that `pomdp-bench score --out` wrote."
        ) from None
    if not isinstance(result, dict) or not result.get("episodes"):
        raise SystemExit(f"results_table: {path} holds no per-episode results; pass a `pomdp-bench score --out` file.")
    return result


def clustered_se(values: dict[int, float], clusters: int) -> float:
    """The cluster-robust (CR1) standard error of the mean over episodes, episode seed s in group
    s % clusters (on Blind Color Matching, s % 32 is the test configuration):
    sqrt(G / (G - 1) * sum_g (sum_{i in g} (x_i - mean))^2) / N over the G occupied groups; with
    groups of equal size, the standard error of the group means."""
    mean = sum(values.values()) / len(values)
    residuals: dict[int, float] = {}
    for seed, v in values.items():
        residuals[seed % clusters] = residuals.get(seed % clusters, 0.0) + v - mean
    g = len(residuals)
    if g < 2:
        raise SystemExit(
            f"results_table: --clusters {clusters} puts all {len(values)} episodes in one group (seeds "
            f"{min(values)}..{max(values)}); a clustered error needs episodes in 2 or more groups."
        )
    return math.sqrt(g / (g - 1) * sum(r * r for r in residuals.values())) / len(values)


def summary_cell(metric: str, values: dict[int, float], clusters: int | None, signed: bool = False) -> str:
    text = cell(metric, *mean_se(list(values.values())), signed=signed)
    if clusters:
        scale, fmt = FORMATS.get(metric, (1.0, ".4f"))
        text += f" [{clustered_se(values, clusters) * scale:{fmt}}]"
    return text


def row(
    path: Path,
    metrics: tuple[str, ...],
    paired_metrics: tuple[str, ...],
    paired: dict | None,
    clusters: int | None = None,
    label: str | None = None,
) -> str:
    result = read_result(path)
    eps = per_episode(result, path, by_seed=paired is not None or clusters is not None)
    if clusters is not None and clusters >= len(eps):
        print(
            f"results_table: {path}: --clusters {clusters} >= its {len(eps)} episodes, so each group holds at most "
            "one: the bracketed error is the per-episode one.",
            file=sys.stderr,
        )
    name = label or result.get("label") or result["agent"]
    loop = f", re-plan every {result['replan_every']}" if result.get("replan_every") and not label else ""
    cells = [f"{name}{loop}"]
    for metric in metrics:
        cells.append(summary_cell(metric, {s: v[metric] for s, v in eps.items()}, clusters))
    if paired is not None:
        common = sorted(set(eps) & set(paired))
        for metric in paired_metrics:
            diffs = {s: eps[s][metric] - paired[s][metric] for s in common}
            cells.append(summary_cell(metric, diffs, clusters, signed=True))
    cells.append(str(len(eps)))
    return "| " + " | ".join(cells) + " |"


def markdown_table(
    results: list[Path],
    paired: Path | None = None,
    clusters: int | None = None,
    metrics: tuple[str, ...] | None = None,
    paired_metrics: tuple[str, ...] | None = None,
    labels: list[str | None] | None = None,
) -> str:
    """One Markdown table, a row per result file: `metrics` (default: the task's), differences in
    `paired_metrics` to `paired` over the episodes both played, `clusters` errors in brackets."""
    if clusters is not None and clusters < 2:
        raise SystemExit(f"results_table: --clusters {clusters}: give 2 or more groups.")
    pairs = per_episode(read_result(paired), paired, by_seed=True) if paired else None
    first = read_result(results[0])
    if metrics is None:
        metrics = MAZE_METRICS if is_maze(first) else tuple(first["episodes"][0]["metrics"])
    if paired_metrics is None:
        paired_metrics = MAZE_PAIRED if is_maze(first) and metrics == MAZE_METRICS else metrics
    head = ["Model"] + [NAMES.get(m, m) for m in metrics]
    if paired is not None:
        ref = read_result(paired)
        who = ref.get("label") or ref["agent"]
        head += [
            f"Δ {NAMES.get(m, m).removesuffix(' %')} vs {who}" + (" (points)" if m == "success" else "")
            for m in paired_metrics
        ]
    head.append("Episodes")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" + "---:|" * (len(head) - 1)]
    for path, label in zip(results, labels or [None] * len(results), strict=True):
        lines.append(row(path, metrics, paired_metrics, pairs, clusters, label))
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", type=Path)
    ap.add_argument("--paired", type=Path, help="a result file of the same episodes to difference against")
    ap.add_argument(
        "--clusters",
        type=int,
        default=None,
        help="also give, in brackets, the standard error over K groups of episodes (seed % K; Blind Color Matching: 32 configurations)",
    )
    args = ap.parse_args()
    print(markdown_table(args.results, args.paired, args.clusters))


if __name__ == "__main__":
    main()
