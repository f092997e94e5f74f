"""The leaderboard: result JSONs -> a Markdown table (Table 1's layout: method x env x metric), a CSV
and a matplotlib figure (one panel per env, the primary metric per method)."""
from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path

from pomdp_plan_bench.scoring.formatting import mean_se
from pomdp_plan_bench.scoring.results import load_result
from pomdp_plan_bench.scoring.splits import check_same_version

_LABELS = {"maze_mse": "Maze MSE", "distance": "Distance", "return": "Return", "mse": "MSE", "psnr": "PSNR",
           "pair_accuracy": "Pair acc.", "success": "Success", "placed": "Cubes placed"}
_ORDER = ("random", "memoryless", "walker", "context-oracle", "oracle")  # reference agents first, then the rest


@dataclass(frozen=True)
class Entry:
    """One (method, env) cell group of the leaderboard, from one result file."""

    method: str
    env_id: str
    metrics: dict[str, dict]  # name -> {"mean", "stderr", "n"}
    directions: dict[str, bool]  # name -> higher is better
    primary: str
    normalized: float | None
    episodes: int
    failed: int
    source: str


def load_entries(paths: list[str | Path]) -> list[Entry]:
    """Read result files; a later file for the same (method, env) replaces an earlier one. A
    closed-loop result (``--replan-every k``) is its own method, named with k.

    Results of two versions of one env, or of a version that is no longer registered, are refused
    (EnvVersionMismatch): they are not comparable."""
    import gymnasium

    found: dict[tuple[str, str], Entry] = {}
    for path in paths:
        data = load_result(path)
        try:
            current = gymnasium.spec(data["env_id"]).id
        except gymnasium.error.Error as exc:  # DeprecatedEnv, VersionNotFound, NameNotFound
            from pomdp_plan_bench.errors import EnvVersionMismatch

            raise EnvVersionMismatch(f"result {path} was scored on {data['env_id']}, which is not a registered env "
                                     f"version ({exc}); score the agent again on the current version.") from exc
        for other in found.values():
            check_same_version(current, other.env_id, f"result {other.source}")
        method = data.get("label") or data["agent"]
        if data.get("replan_every") is not None:  # a closed-loop number must never pass for an open-loop one
            method = f"{method} (closed loop, k={data['replan_every']})"
        normalized = data.get("normalized_score")
        if normalized is None:  # scored before the references were stored: use them now
            from pomdp_plan_bench.scoring.references import normalized_score

            mean = data["metrics"].get(data["primary_metric"], {}).get("mean")
            normalized = normalized_score(data["env_id"], mean, data["primary_metric"]) if mean is not None else None
        entry = Entry(method=method, env_id=data["env_id"], metrics=data["metrics"],
                      directions=data.get("metric_directions", {}), primary=data["primary_metric"],
                      normalized=normalized, episodes=len(data["episodes"]),
                      failed=data["failed"], source=str(path))
        found[(method, entry.env_id)] = entry
    return list(found.values())


def _methods(entries: list[Entry]) -> list[str]:
    names = {e.method for e in entries}
    return [m for m in _ORDER if m in names] + sorted(names - set(_ORDER))


def _envs(entries: list[Entry]) -> list[str]:
    """The envs in registration order (the suite's own first), then any others by name."""
    from pomdp_plan_bench.registration import ENTRIES

    found = {e.env_id for e in entries}
    known = [e.id for e in ENTRIES if e.id in found]
    return known + sorted(found - set(known))


def _columns(entries: list[Entry], env_id: str) -> list[tuple[str, bool]]:
    """(metric, higher is better) of an env, in the order the results list them."""
    cols: dict[str, bool] = {}
    mine = [e for e in entries if e.env_id == env_id]
    for e in mine:  # the protocol's order (directions lists every metric), then any others
        for name in list(e.directions) + list(e.metrics):
            cols.setdefault(name, e.directions.get(name, True))
    present = {name for e in mine for name in e.metrics}
    return [(name, up) for name, up in cols.items() if name in present]


def _fmt(summary: dict | None) -> str:
    if summary is None:
        return "–"
    return mean_se(summary.get("mean"), summary.get("stderr"))


def _family(env_id: str) -> str:
    import gymnasium

    from pomdp_plan_bench.errors import InvalidEnvArgument
    from pomdp_plan_bench.scoring.tasks import task_for

    try:
        return task_for(env_id).name
    except (gymnasium.error.Error, InvalidEnvArgument, ImportError):  # not registered here: its own family
        return env_id


_FAMILY_TITLES = {"maze": "2D Memory Maze", "smnist": "Superimposed MNIST", "bcm": "Blind Color Matching"}


def to_markdown(entries: list[Entry]) -> str:
    """Table 1's content per task family, one table per env (rows: methods; columns: metrics, with
    the direction each is better in), then one table of normalized scores (methods x envs)."""
    index = {(e.method, e.env_id): e for e in entries}
    envs, methods = _envs(entries), _methods(entries)
    families: dict[str, list[str]] = {}
    for env_id in envs:
        families.setdefault(_family(env_id), []).append(env_id)
    out = []
    for family, fam_envs in families.items():
        out.append(f"### {_FAMILY_TITLES.get(family, family)}\n")
        for env_id in fam_envs:  # one table per env, so a table is a few columns wide
            cols = _columns(entries, env_id)
            if len(fam_envs) > 1:
                out.append(f"#### {env_id}\n")
            head = ["Method"] + [f"{_LABELS.get(n, n)} ({'↑' if up else '↓'})" for n, up in cols]
            out.append("| " + " | ".join(head) + " |")
            out.append("|" + "|".join(["---"] + ["---:"] * len(cols)) + "|")
            for method in methods:
                if (method, env_id) in index:
                    cells = [_fmt(index[(method, env_id)].metrics.get(n)) for n, _ in cols]
                    out.append("| " + " | ".join([f"`{method}`"] + cells) + " |")
            out.append("")
    out.append("### Normalized score\n")
    out.append("100 × (score − random) / (oracle − random) on each env's primary metric "
               "(Return, pair identification accuracy, Success); episodes scored in brackets, failed episodes marked.\n")
    out.append("| Method | " + " | ".join(envs) + " |")
    out.append("|" + "|".join(["---"] + ["---:"] * len(envs)) + "|")
    for method in methods:
        cells = []
        for env_id in envs:
            e = index.get((method, env_id))
            if e is None:
                cells.append("–")
                continue
            norm = "–" if e.normalized is None else f"{round(e.normalized, 1) + 0.0:.1f}"  # + 0.0: no "-0.0"
            cells.append(f"{norm} ({e.episodes}{f', {e.failed} failed' if e.failed else ''})")
        out.append("| " + " | ".join([f"`{method}`"] + cells) + " |")
    out.append("")
    return "\n".join(out)


def to_csv(entries: list[Entry]) -> str:
    """Long format: method, env_id, metric, mean, stderr, n, higher_is_better, normalized_score."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["method", "env_id", "metric", "mean", "stderr", "n", "higher_is_better", "normalized_score"])
    for env_id in _envs(entries):
        for method in _methods(entries):
            for e in entries:
                if e.method != method or e.env_id != env_id:
                    continue
                for name, s in e.metrics.items():
                    writer.writerow([method, env_id, name, s.get("mean"), s.get("stderr"), s.get("n"),
                                     e.directions.get(name, True), "" if e.normalized is None else e.normalized])
    return buf.getvalue()


def to_figure(entries: list[Entry], path: str | Path) -> Path:
    """A PNG: one panel per env, a labelled bar per method of its primary metric (± standard error)."""
    import matplotlib

    matplotlib.use("Agg")  # no display needed; must precede pyplot
    import matplotlib.pyplot as plt

    envs, methods = _envs(entries), _methods(entries)
    index = {(e.method, e.env_id): e for e in entries}
    # One panel a row, drawn at the docs' text width (7 in at 100 dpi), so its text shows at full size there.
    rows = len(envs)
    height = 0.9 + 0.3 * len(methods)
    fig, axes = plt.subplots(rows, 1, figsize=(7.0, height * rows), squeeze=False)
    for ax, env_id in zip(axes.ravel(), envs):
        present = [m for m in methods if (m, env_id) in index]
        primary = index[(present[0], env_id)].primary
        summaries = [index[(m, env_id)].metrics[primary] for m in present]
        means = [s["mean"] or 0.0 for s in summaries]
        errs = [s["stderr"] or 0.0 for s in summaries]
        y = range(len(present))
        ax.barh(y, means, xerr=errs, color=[f"C{methods.index(m)}" for m in present], capsize=3)
        ax.set_yticks(y, present, fontsize=10)
        ax.invert_yaxis()  # the table's order, top to bottom
        span = max([abs(m) + e for m, e in zip(means, errs)] + [1e-12])
        for i, (s, m, e) in enumerate(zip(summaries, means, errs)):  # the value, so a zero bar reads "0"
            ax.text(max(m + e, 0) + 0.02 * span, i, mean_se(s["mean"], s["stderr"]), va="center", fontsize=9)
        ax.set_xlim(min(0.0, min(means)) * 1.1, span * 1.45)
        up = index[(present[0], env_id)].directions.get(primary, True)
        ax.set_title(f"{env_id}: {_LABELS.get(primary, primary)} ({'higher' if up else 'lower'} is better)",
                     fontsize=11, loc="left")
        ax.tick_params(axis="x", labelsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, path)
    return path


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_leaderboard(results: list[str | Path], markdown: str | Path | None = None, csv_path: str | Path | None = None,
                      figure: str | Path | None = None, title: str = "Leaderboard") -> str:
    """Aggregate `results` and write whichever outputs are given; return the Markdown."""
    entries = load_entries(results)
    if not entries:
        raise ValueError("leaderboard: no result files given; pass the JSON files `pomdp-bench score --out` wrote.")
    md = to_markdown(entries)
    if markdown is not None:
        intro = (f"# {title}\n\nGenerated by `pomdp-bench leaderboard` from {len(entries)} result file(s); "
                 f"each cell is mean ± standard error over the test episodes.\n\n")
        rel = os.path.relpath(Path(figure), Path(markdown).parent) if figure is not None else None
        fig_line = f"![leaderboard]({rel})\n\n" if rel is not None else ""
        _write(Path(markdown), intro + fig_line + md)
    if csv_path is not None:
        _write(Path(csv_path), to_csv(entries))
    if figure is not None:
        to_figure(entries, figure)
    return md
