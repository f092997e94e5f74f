"""The results page's tables from score JSONs: each metric ± standard error, and paired differences.

    python benchmarks/results_table.py runs/null-x0-6k-500.json runs/ssm-x0-6k-500.json --paired runs/null-x0-6k-500.json
    python benchmarks/results_table.py runs/smnist-rnn-x0-500.json --paired smnist-memoryless-500.json

Each row is one result file (its label, else its agent string). The columns are the task's
metrics: on a maze success, Return and Distance, Success read per episode (distance 0 at the end:
the episode ended on the goal), so files written before the Success metric existed give the same
figure; on any other task every metric the first file's episodes report (SMNIST: MSE, PSNR, pair
accuracy; Blind Color Matching: success, cubes placed, Return). With --paired, every row also gets
its difference in each metric to that file over the episodes both played (the same test seeds),
with the standard error of the per-episode differences.
"""

from __future__ import annotations

import argparse
import json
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


def per_episode(result: dict) -> dict[int, dict[str, float]]:
    out = {}
    for e in result["episodes"]:
        m = dict(e["metrics"])
        if "distance" in m:
            m["success"] = float(m["distance"] == 0.0)
        out[e["seed"]] = m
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


def row(path: Path, metrics: tuple[str, ...], paired_metrics: tuple[str, ...], paired: dict | None) -> str:
    result = read_result(path)
    eps = per_episode(result)
    name = result.get("label") or result["agent"]
    loop = f", re-plan every {result['replan_every']}" if result.get("replan_every") else ""
    cells = [f"{name}{loop}"]
    for metric in metrics:
        cells.append(cell(metric, *mean_se([v[metric] for v in eps.values()])))
    if paired is not None:
        common = sorted(set(eps) & set(paired))
        for metric in paired_metrics:
            cells.append(cell(metric, *mean_se([eps[s][metric] - paired[s][metric] for s in common]), signed=True))
    cells.append(str(len(eps)))
    return "| " + " | ".join(cells) + " |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", type=Path)
    ap.add_argument("--paired", type=Path, help="a result file of the same episodes to difference against")
    args = ap.parse_args()
    paired = per_episode(read_result(args.paired)) if args.paired else None
    first = read_result(args.results[0])
    if is_maze(first):
        metrics, paired_metrics = MAZE_METRICS, MAZE_PAIRED
    else:
        metrics = paired_metrics = tuple(first["episodes"][0]["metrics"])
    head = ["Model"] + [NAMES.get(m, m) for m in metrics]
    if paired is not None:
        ref = read_result(args.paired)
        who = ref.get("label") or ref["agent"]
        head += [
            f"Δ {NAMES.get(m, m).removesuffix(' %')} vs {who}" + (" (points)" if m == "success" else "")
            for m in paired_metrics
        ]
    head.append("Episodes")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" + "---:|" * (len(head) - 1))
    for path in args.results:
        print(row(path, metrics, paired_metrics, paired))


if __name__ == "__main__":
    main()
