"""The results page's maze table from score JSONs: success, Return, Distance ± standard error, and paired differences.

    python benchmarks/results_table.py runs/null-x0-6k-500.json runs/ssm-x0-6k-500.json --paired runs/null-x0-6k-500.json

Each row is one result file (its label, else its agent string). Success is read per episode
(distance 0 at the end: the episode ended on the goal), so files written before the Success
metric existed give the same figure. With --paired, every row also gets its difference in success
and Return to that file over the episodes both played (the same test seeds), with the standard
error of the per-episode differences.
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


def per_episode(result: dict) -> dict[int, dict[str, float]]:
    out = {}
    for e in result["episodes"]:
        m = dict(e["metrics"])
        m["success"] = float(m.get("distance", 1.0) == 0.0)
        out[e["seed"]] = m
    return out


def row(path: Path, paired: dict[int, dict[str, float]] | None) -> str:
    result = json.loads(path.read_text())
    eps = per_episode(result)
    name = result.get("label") or result["agent"]
    loop = f", re-plan every {result['replan_every']}" if result.get("replan_every") else ""
    cells = [f"{name}{loop}"]
    for metric, scale in (("success", 100.0), ("return", 1.0), ("distance", 1.0)):
        m, se = mean_se([v[metric] for v in eps.values()])
        cells.append(f"{m * scale:.1f} ± {se * scale:.1f}" if metric == "success" else f"{m:.3f} ± {se:.3f}")
    if paired is not None:
        common = sorted(set(eps) & set(paired))
        for metric, scale in (("success", 100.0), ("return", 1.0)):
            m, se = mean_se([eps[s][metric] - paired[s][metric] for s in common])
            cells.append(f"{m * scale:+.1f} ± {se * scale:.1f}" if metric == "success" else f"{m:+.3f} ± {se:.3f}")
    cells.append(str(len(eps)))
    return "| " + " | ".join(cells) + " |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", type=Path)
    ap.add_argument("--paired", type=Path, help="a result file of the same episodes to difference against")
    args = ap.parse_args()
    paired = per_episode(json.loads(args.paired.read_text())) if args.paired else None
    head = ["Model", "Success %", "Return", "Distance"]
    if paired is not None:
        ref = json.loads(args.paired.read_text())
        who = ref.get("label") or ref["agent"]
        head += [f"Δ Success vs {who} (points)", f"Δ Return vs {who}"]
    head.append("Episodes")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" + "---:|" * (len(head) - 1))
    for path in args.results:
        print(row(path, paired))


if __name__ == "__main__":
    main()
