"""The results page's generated tables, from the committed score files.

    python docs/scripts/results_page.py          # rewrite the tables in docs/results.md
    python docs/scripts/results_page.py --check  # exit 1 if the page and the score files disagree

The tables: the headline (between the `headline` markers); the harder mazes' rows (between the
`harder-mazes` markers, one `[[task_row]]` of claims.toml each: public and hidden success, public
return, and the task's context-oracle on the same hidden episodes); and each task table (between
`table:NAME` markers, one `[[table]]` of claims.toml each, written by `results_table.py`); and each
learning curve (between `curve:NAME` markers, one `[[curve]]` each: validation success per kept
checkpoint from `baselines/checkpoints/curves/`, each step paired against the run's previous one,
and the first two runs against each other where both kept that step).

Each row is one claim of `docs/scripts/claims.toml`: the paper's value, the suite's (mean ± standard
error over the episodes of the score file, or the paired difference over the episodes two files
share), and a verdict by two standard errors:

* a value claim: "at the paper's level" when the paper's number lies within two standard errors of
  the suite's, else "below the paper" / "above the paper";
* an order claim (the paper says A beats B): "supported" when A − B is more than two standard errors
  above 0, "contradicted" when it is more than two below, else "not resolved".

A claim whose score file is not committed yet is "pending", with the reason the spec gives.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # results_table.py beside this script
import results_table

ROOT = Path(__file__).resolve().parents[2]
CLAIMS = ROOT / "docs" / "scripts" / "claims.toml"
PAGE = ROOT / "docs" / "results.md"
START, END = "<!-- headline:start -->", "<!-- headline:end -->"
RESULTS = "baselines/checkpoints/results"
CURVES = "baselines/checkpoints/curves"
PERCENT = {"success"}  # shown in percent (and differences in points)


@dataclass(frozen=True)
class Row:
    """One line of the headline table."""

    claim: str
    paper: str
    suite: str
    files: str
    verdict: str


def per_episode(path: Path, metric: str) -> dict[tuple[str, int], float]:
    """{episode key: metric} over the score file's episodes that report `metric`.

    A public episode is keyed by its seed; a hidden one (its seed is not in the file) by its index
    under the secret's hash, so two files pair only where they played the same hidden episodes.
    """
    data = json.loads(path.read_text())
    secret = data.get("secret_sha256")
    return {
        (secret or "public", int(e["index"] if secret else e["seed"])): float(e["metrics"][metric])
        for e in data["episodes"]
        if metric in e.get("metrics", {})
    }


def show(value: float, metric: str, signed: bool = False) -> str:
    scale, digits = (100.0, 1) if metric in PERCENT else (1.0, 3)
    return f"{value * scale:{'+' if signed else ''}.{digits}f}"


def unit(metric: str) -> str:
    return " %" if metric in PERCENT else ""


def row(claim: dict) -> Row:
    metric = claim["metric"]
    name = f"{claim['claim']} ({claim['source']})"
    paper = claim.get("paper")
    if paper is None:
        paper_text = claim["paper_metric"]
    elif claim["kind"] == "order":
        points = " points" if metric in PERCENT else ""
        paper_text = f"{show(paper, metric, signed=True)}{points} ({claim['paper_metric']})"
    else:
        paper_text = f"{show(paper, metric)}{unit(metric)} ({claim['paper_metric']})"
    if claim["kind"] == "value":
        paths = [ROOT / claim["result"]]
    else:
        paths = [ROOT / claim["better"], ROOT / claim["worse"]]
    files = ", ".join(f"`{p.relative_to(ROOT).name}`" for p in paths)
    if not all(p.is_file() for p in paths):
        return Row(name, paper_text, "—", files, f"pending: {claim.get('pending', 'no score file yet')}")
    if claim["kind"] == "value":
        values = list(per_episode(paths[0], metric).values())
        mean, se = results_table.mean_se(values)
        suite = f"{show(mean, metric)} ± {show(se, metric)}{unit(metric)} (n = {len(values)})"
        if abs(mean - paper) <= 2 * se:
            verdict = "at the paper's level"
        else:
            verdict = "below the paper" if mean < paper else "above the paper"
        return Row(name, paper_text, suite, files, verdict)
    a, b = (per_episode(p, metric) for p in paths)
    shared = sorted(set(a) & set(b))
    if len(shared) < 2:
        return Row(name, paper_text, "—", files, "pending: the two files share fewer than two episodes")
    diff, se = results_table.mean_se([a[s] - b[s] for s in shared])
    suite = f"{show(diff, metric, signed=True)} ± {show(se, metric)}{' points' if metric in PERCENT else ''} (paired, n = {len(shared)})"
    if diff - 2 * se > 0:
        verdict = "supported"
    elif diff + 2 * se < 0:
        verdict = "contradicted"
    else:
        verdict = "not resolved (within two standard errors)"
    return Row(name, paper_text, suite, files, verdict)


def table() -> str:
    claims = tomllib.loads(CLAIMS.read_text())["claim"]
    lines = [
        "| Claim (source) | Paper | Suite | Score files | Verdict |",
        "|---|---:|---:|---|---|",
    ]
    for r in map(row, claims):
        lines.append(f"| {r.claim} | {r.paper} | {r.suite} | {r.files} | {r.verdict} |")
    return "\n".join(lines)


def summary_text(values: list[float], metric: str) -> str:
    """'mean ± se' of a metric's values, as the tables show it."""
    mean, se = results_table.mean_se(values)
    return f"{show(mean, metric)} ± {show(se, metric)}"


def metric_text(path: Path, metric: str) -> str:
    """'mean ± se' of a score file's metric, or '—' while the file is not committed."""
    if not path.is_file():
        return "—"
    return summary_text(list(per_episode(path, metric).values()), metric)


def task_table() -> str:
    """The harder mazes' rows: each `[[task_row]]` of claims.toml, read from its score files."""
    lines = [
        "| Task | Model | Success %, public 500 | Success %, hidden 200 | Return, public | context-oracle, hidden |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in tomllib.loads(CLAIMS.read_text())["task_row"]:
        public = ROOT / RESULTS / f"{r['name']}-500.json"
        hidden = ROOT / RESULTS / "hidden" / f"{r['name']}-secret-200.json"
        oracle = ""
        if "oracle" in r:
            oracle_file = ROOT / RESULTS / "hidden" / f"{r['oracle']}-secret-200.json"
            oracle = f"{metric_text(oracle_file, 'success')} %"
        cells = [metric_text(public, "success"), metric_text(hidden, "success"), metric_text(public, "return")]
        lines.append(f"| {r['task']} | {r['model']} | {' | '.join(cells)} | {oracle} |")
    return "\n".join(lines)


def score_table(spec: dict) -> str:
    """One `[[table]]` of claims.toml as results_table.py writes it, from the public score files."""
    where = ROOT / RESULTS
    return results_table.markdown_table(
        [where / r["file"] for r in spec["rows"]],
        paired=where / spec["paired"] if "paired" in spec else None,
        clusters=spec.get("clusters"),
        metrics=tuple(spec["metrics"]) if "metrics" in spec else None,
        paired_metrics=tuple(spec["paired_metrics"]) if "paired_metrics" in spec else None,
        labels=[r.get("label") for r in spec["rows"]],
    )


def paired_text(a: list[float], b: list[float]) -> str:
    """'+d ± se' points of a − b over the episodes both lists hold (the same validation episodes)."""
    diff, se = results_table.mean_se([x - y for x, y in zip(a, b, strict=True)])
    return f"{show(diff, 'success', signed=True)} ± {show(se, 'success')}"


def curve_points(run: dict) -> dict[int, tuple[dict, str]]:
    """{step: (curve row, note)} over a `[[curve]]` run's files (a file's `note` marks its rows)."""
    points: dict[int, tuple[dict, str]] = {}
    for entry in run["files"]:
        for r in json.loads((ROOT / CURVES / entry["file"]).read_text())["rows"]:
            points[int(r["step"])] = (r, entry.get("note", ""))
    return points


def curve_table(spec: dict) -> str:
    """One `[[curve]]` of claims.toml: validation success by training step, one column pair a run."""
    runs = [curve_points(run) for run in spec["runs"]]
    labels = [run["label"] for run in spec["runs"]]
    header = ["Training step"]
    for label in labels:
        header += [label, "vs previous"]
    if len(runs) > 1:
        header.append(f"{labels[0]} − {labels[1]}")
    lines = ["| " + " | ".join(header) + " |", "|" + "---:|" * len(header)]
    previous: list[list[float] | None] = [None] * len(runs)
    for step in sorted(set().union(*runs)):
        notes = {points[step][1] for points in runs if step in points and points[step][1]}
        cells = [f"{step:,}" + "".join(f" ({n})" for n in sorted(notes))]
        for i, points in enumerate(runs):
            if step not in points:
                cells += ["", ""]
                continue
            r = points[step][0]
            hits = [float(v) for v in r["per_episode"]]
            cells.append(f"{summary_text(hits, 'success')} %")
            cells.append(paired_text(hits, previous[i]) if previous[i] is not None else "")
            previous[i] = hits
        if len(runs) > 1:
            both = step in runs[0] and step in runs[1]
            cells.append(paired_text(runs[0][step][0]["per_episode"], runs[1][step][0]["per_episode"]) if both else "")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def blocks() -> dict[str, Callable[[], str]]:
    """Each generated block of the page by its marker name."""
    made: dict[str, Callable[[], str]] = {"headline": table, "harder-mazes": task_table}
    for spec in tomllib.loads(CLAIMS.read_text())["table"]:
        made[f"table:{spec['name']}"] = lambda spec=spec: score_table(spec)
    for spec in tomllib.loads(CLAIMS.read_text()).get("curve", []):
        made[f"curve:{spec['name']}"] = lambda spec=spec: curve_table(spec)
    return made


def render(page: str) -> str:
    """`page` with the text between each block's markers replaced by its generated table."""
    for name, make in blocks().items():
        start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
        if start not in page or end not in page:
            raise SystemExit(f"{PAGE}: the markers {start} and {end} are missing; put them where the table goes.")
        head, rest = page.split(start, 1)
        _, tail = rest.split(end, 1)
        page = f"{head}{start}\n{make()}\n{end}{tail}"
    return page


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the page's tables are not the generated ones")
    args = parser.parse_args()
    page = PAGE.read_text()
    new = render(page)
    if args.check:
        if new != page:
            print(f"{PAGE} disagrees with the score files; run `python docs/scripts/results_page.py`.", file=sys.stderr)
            sys.exit(1)
        return
    PAGE.write_text(new)


if __name__ == "__main__":
    main()
