"""The leaderboard: result JSONs -> a Markdown table (Table 1's layout: method x env x metric), a CSV
and a matplotlib figure (one panel per env, the primary metric per method)."""

from __future__ import annotations

import csv
import io
import math
import os
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from pomdp_plan_bench.errors import LeaderboardError, TamperedResult
from pomdp_plan_bench.fileio import atomic_path, atomic_write_text
from pomdp_plan_bench.scoring.formatting import mean_se
from pomdp_plan_bench.scoring.results import MetricSummary, load_result
from pomdp_plan_bench.scoring.splits import check_same_version

_ORDER = ("random", "memoryless", "walker", "context-oracle", "oracle")  # reference agents first, then the rest
_TOLERANCE = 1e-9  # relative: a summary recomputed from the episodes must match the stored one


@dataclass(frozen=True)
class Entry:
    """One (method, env) cell group of the leaderboard, from one result file."""

    method: str
    env_id: str
    metrics: dict[str, dict]  # name -> {"mean", "stderr", "n"}, recomputed from the episodes
    directions: dict[str, bool]  # name -> higher is better
    primary: str
    normalized: float | None  # recomputed from the per-episode values and the stored references
    episodes: int
    failed: int
    source: str
    protocol: str = "public-test"  # "public-test" or "secret", then the isolation mark where it is weak
    family: str = ""
    title: str = ""
    labels: dict[str, str] = field(default_factory=dict)


def _close(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return abs(a - b) <= _TOLERANCE * max(1.0, abs(a), abs(b))


def _recompute(data: dict, path: str | Path) -> dict[str, dict]:
    """The metric summaries of a result, recomputed from its per-episode values; TamperedResult if the
    stored ones (or the failure count) differ."""
    episodes = data.get("episodes")
    if not isinstance(episodes, list) or not episodes:
        raise TamperedResult(f"result file {path} has no per-episode records; it cannot be checked.")
    failed = sum(e.get("status") != "ok" for e in episodes)
    if failed != data.get("failed"):
        raise TamperedResult(
            f"result file {path} says {data.get('failed')} episodes failed, its records show {failed}."
        )
    out = {}
    for name, stored in data["metrics"].items():
        values = [e["metrics"][name] for e in episodes if name in e.get("metrics", {})]
        s = MetricSummary.of(values)
        mean, stderr = (None if math.isnan(s.mean) else s.mean), (None if math.isnan(s.stderr) else s.stderr)
        if not (_close(mean, stored.get("mean")) and _close(stderr, stored.get("stderr")) and s.n == stored.get("n")):
            raise TamperedResult(
                f"result file {path}: its {name!r} summary ({stored}) does not follow from its "
                f"{len(episodes)} per-episode values (mean {mean}, n {s.n}); it was edited."
            )
        out[name] = {"mean": mean, "stderr": stderr, "n": s.n}
    return out


def load_entries(paths: Sequence[str | Path], keep: Sequence[str | Path] | None = None) -> list[Entry]:
    """Read and check result files. Each file's digest and its summaries against its own
    per-episode values are checked, and the normalized score is recomputed, never read. Two files
    for the same (method, env, protocol) are refused unless `keep` names the one to use. A
    closed-loop result (``--replan-every k``) is its own method, named with k; a secret-seed result
    is marked [secret].

    Results of two versions of one env, or of a version that is no longer registered, are refused
    (EnvVersionMismatch): they are not comparable."""
    import gymnasium

    from pomdp_plan_bench.errors import EnvVersionMismatch, InvalidEnvArgument
    from pomdp_plan_bench.scoring.references import normalized_score
    from pomdp_plan_bench.scoring.tasks import resolve_spec, task_for

    kept = {str(Path(k).resolve()) for k in keep or []}
    found: dict[tuple[str, str], Entry] = {}
    for path in paths:
        data = load_result(path)
        try:
            spec = resolve_spec(data.get("env_import") or data["env_id"])
        except (gymnasium.error.Error, InvalidEnvArgument) as exc:
            raise EnvVersionMismatch(
                f"result {path} was scored on {data['env_id']}, which is not a registered env "
                f"version ({exc}); score the agent again on the current version."
            ) from exc
        current = spec.id
        for other in found.values():
            check_same_version(current, other.env_id, f"result {other.source}")
        metrics = _recompute(data, path)
        try:
            task = task_for(current)
        except InvalidEnvArgument:
            task = None
        if task is not None and data["primary_metric"] != task.primary:
            raise TamperedResult(
                f"result file {path} ranks by {data['primary_metric']!r}, but the task of {current} "
                f"ranks by {task.primary!r}."
            )
        directions = (
            {m.name: m.higher_is_better for m in task.metrics}
            if task is not None
            else data.get("metric_directions", {})
        )
        labels = {m.name: m.label for m in task.metrics} if task is not None else data.get("metric_labels", {})
        protocol = data.get("protocol", "public-test")
        if data.get("limits", {}).get("isolated") is False and data["agent"] != "oracle":
            protocol += " (in-process)"  # a development run: the agent shared the harness's process
        elif data.get("limits", {}).get("isolation") in WEAK_ISOLATION:
            protocol += f" (agent as {WEAK_ISOLATION[data['limits']['isolation']]})"
        _check_reserved(data, path)
        method = data.get("label") or data["agent"]
        if data.get("replan_every") is not None:  # a closed-loop number must never pass for an open-loop one
            method = f"{method} (closed loop, k={data['replan_every']})"
        if protocol == "secret":
            method = f"{method} [secret]"
        mean = metrics.get(data["primary_metric"], {}).get("mean")
        normalized = normalized_score(current, mean, data["primary_metric"]) if mean is not None else None
        entry = Entry(
            method=method,
            env_id=current,
            metrics=metrics,
            directions=directions,
            primary=data["primary_metric"],
            normalized=normalized,
            episodes=len(data["episodes"]),
            failed=data["failed"],
            source=str(path),
            protocol=protocol,
            family=task.name if task is not None else data.get("task", current),
            title=(task.title if task is not None else data.get("task_title")) or data.get("task", current),
            labels=labels,
        )
        key = (method, entry.env_id)
        if key in found:
            earlier = found[key]
            mine, theirs = str(Path(path).resolve()) in kept, str(Path(earlier.source).resolve()) in kept
            if mine == theirs:
                raise LeaderboardError(
                    f"results {earlier.source} and {path} are both {method!r} on {entry.env_id}; give them different "
                    f"--label values when scoring, or pass --keep FILE to say which one the leaderboard shows."
                )
            if theirs:
                continue
        found[key] = entry
    return list(found.values())


# Isolation levels weaker than another user (scoring.isolation), as the leaderboard names them.
WEAK_ISOLATION = {"process": "the scorer's user", "group": "the scorer's user, unsupervised", "root": "root"}


def _check_reserved(data: dict, path: str | Path) -> None:
    """Refuse a result that carries a reference agent's name but is not that reference agent's run."""
    from pomdp_plan_bench.agents import REFERENCE_AGENTS

    reserved = {n.casefold(): n for n in REFERENCE_AGENTS}
    label, agent = data.get("label"), str(data.get("agent"))
    name = " ".join(str(label).split()).casefold() if label is not None else None
    if name in reserved and label != agent:
        raise TamperedResult(
            f"result file {path} is labelled {label!r}, a reference agent's name, but scored agent {agent!r}; "
            f"the leaderboard keeps reference names for the reference agents: score it again with another --label."
        )


def entries_from_csv(path: str | Path) -> list[Entry]:
    """The entries a CSV written by `to_csv` holds (it records no failed episodes: 0 each)."""
    from collections import defaultdict

    from pomdp_plan_bench.scoring.tasks import task_for

    metrics: dict[tuple[str, str], dict] = defaultdict(dict)
    normalized: dict[tuple[str, str], float | None] = {}
    with Path(path).open(newline="") as f:
        for row in csv.DictReader(f):
            key = (row["method"], row["env_id"])
            metrics[key][row["metric"]] = {
                "mean": float(row["mean"]),
                "stderr": float(row["stderr"]),
                "n": int(row["n"]),
            }
            normalized[key] = float(row["normalized_score"]) if row["normalized_score"] else None
    entries = []
    for (method, env_id), found in metrics.items():
        task = task_for(env_id)
        order = [m.name for m in task.metrics if m.name in found]  # the protocol's column order, as a result file has
        found = {name: found[name] for name in order}
        entries.append(
            Entry(
                method=method,
                env_id=env_id,
                metrics=found,
                directions={m.name: m.higher_is_better for m in task.metrics},
                primary=task.primary,
                normalized=normalized[(method, env_id)],
                episodes=found[task.primary]["n"],
                failed=0,
                source=str(path),
                family=task.name,
                title=task.title or task.name,
                labels={m.name: m.label for m in task.metrics},
            )
        )
    return entries


def _methods(entries: list[Entry], trained_first: bool = False) -> list[str]:
    """The row order: the reference agents (in `_ORDER`) then the rest by name, or with
    `trained_first` the rest first and the reference agents after them."""
    names = {e.method for e in entries}
    if not trained_first:
        return [m for m in _ORDER if m in names] + sorted(names - set(_ORDER))
    base = {m: m.split(" (")[0].split(" [")[0] for m in names}  # "walker (closed loop, k=1)" is the walker
    references = sorted((m for m in names if base[m] in _ORDER), key=lambda m: (_ORDER.index(base[m]), m))
    return sorted(names - set(references)) + references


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


def _label(entries: list[Entry], env_id: str, name: str) -> str:
    return next((e.labels[name] for e in entries if e.env_id == env_id and name in e.labels), name)


def to_markdown(entries: list[Entry], trained_first: bool = False) -> str:
    """Table 1's content per task family, one table per env (rows: methods; columns: metrics, with
    the direction each is better in), then one table of normalized scores (methods x envs). The
    reference agents' rows come first, or last with `trained_first`."""
    index = {(e.method, e.env_id): e for e in entries}
    envs, methods = _envs(entries), _methods(entries, trained_first)
    families: dict[str, list[str]] = {}
    titles: dict[str, str] = {}
    for env_id in envs:
        first = next(e for e in entries if e.env_id == env_id)
        families.setdefault(first.family, []).append(env_id)
        titles.setdefault(first.family, first.title)
    out = []
    for family, fam_envs in families.items():
        out.append(f"### {titles[family]}\n")
        for env_id in fam_envs:  # one table per env, so a table is a few columns wide
            cols = _columns(entries, env_id)
            if len(fam_envs) > 1:
                out.append(f"#### {env_id}\n")
            head = ["Method"] + [f"{_label(entries, env_id, n)} ({'↑' if up else '↓'})" for n, up in cols]
            out.append("| " + " | ".join(head) + " |")
            out.append("|" + "|".join(["---"] + ["---:"] * len(cols)) + "|")
            for method in methods:
                if (method, env_id) in index:
                    cells = [_fmt(index[(method, env_id)].metrics.get(n)) for n, _ in cols]
                    out.append("| " + " | ".join([f"`{method}`"] + cells) + " |")
            out.append("")
    out.append("### Normalized score\n")
    out.append(
        "100 × (score − random) / (oracle − random) on each env's primary metric "
        "(mazes: Success; SMNIST: pair identification accuracy; Blind Color Matching: Success), recomputed "
        "from the per-episode values; episodes scored in brackets, failed episodes and the test protocol "
        "marked (public: test seeds 0..n-1; secret: hidden seeds).\n"
    )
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
            proto = (
                e.protocol.replace("public-test", "public")
                .replace(" (in-process)", ", in-process")
                .replace(" (agent as ", ", agent as ")
                .replace(")", "")
            )
            cells.append(f"{norm} ({e.episodes}, {proto}{f', {e.failed} failed' if e.failed else ''})")
        out.append("| " + " | ".join([f"`{method}`"] + cells) + " |")
    out.append("")
    return "\n".join(out)


def to_csv(entries: list[Entry], trained_first: bool = False) -> str:
    """Long format: method, env_id, metric, mean, stderr, n, higher_is_better, normalized_score."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["method", "env_id", "metric", "mean", "stderr", "n", "higher_is_better", "normalized_score"])
    for env_id in _envs(entries):
        for method in _methods(entries, trained_first):
            for e in entries:
                if e.method != method or e.env_id != env_id:
                    continue
                for name, s in e.metrics.items():
                    writer.writerow(
                        [
                            method,
                            env_id,
                            name,
                            s.get("mean"),
                            s.get("stderr"),
                            s.get("n"),
                            e.directions.get(name, True),
                            "" if e.normalized is None else e.normalized,
                        ]
                    )
    return buf.getvalue()


def to_text(markdown: str) -> str:
    """The Markdown of `to_markdown` as plain text for a terminal: headings underlined, each table's
    columns padded to one width, code marks dropped."""
    out: list[str] = []
    table: list[list[str]] = []

    def flush() -> None:
        if table:
            widths = [max(len(row[i]) for row in table if i < len(row)) for i in range(len(table[0]))]
            for r, row in enumerate(table):
                cells = [c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths))]
                out.append("  ".join(cells).rstrip())
                if r == 0:
                    out.append("  ".join("-" * w for w in widths))
            table.clear()

    for line in markdown.splitlines():
        if line.startswith("|"):
            cells = [c.strip().replace("`", "") for c in line.strip().strip("|").split("|")]
            if not all(set(c) <= set("-:") for c in cells):  # the Markdown separator row
                table.append(cells)
            continue
        flush()
        if line.startswith("#"):
            title = line.lstrip("#").strip()
            out.extend([title, "=" * len(title) if line.startswith("# ") else "-" * len(title)])
        else:
            out.append(line.replace("`", ""))
    flush()
    return "\n".join(out).strip() + "\n"


def _unit_range(means: list[float], errs: list[float]) -> bool:
    """Whether a panel's values (± their errors) all lie in [0, 1]: a rate, drawn on [0, 1]."""
    return all(m - e >= -1e-9 and m + e <= 1 + 1e-9 for m, e in zip(means, errs))


def to_figure(entries: list[Entry], path: str | Path, trained_first: bool = False) -> Path:
    """A PNG: one panel per env, a labelled bar per method of its primary metric (± standard error).

    Each panel is as tall as its own rows; a metric whose values all lie in [0, 1] (returns,
    success rates, accuracies) is drawn on exactly [0, 1], the values printed right of the axis."""
    import matplotlib

    matplotlib.use("Agg")  # no display needed; must precede pyplot
    import matplotlib.pyplot as plt
    from matplotlib.transforms import blended_transform_factory

    envs, methods = _envs(entries), _methods(entries, trained_first)
    index = {(e.method, e.env_id): e for e in entries}
    present = {env_id: [m for m in methods if (m, env_id) in index] for env_id in envs}
    # One panel a row, drawn at the docs' text width (9 in at 100 dpi), its height following its rows.
    heights = [0.9 + 0.3 * len(present[env_id]) for env_id in envs]
    names = {m: textwrap.fill(m, 44) for m in methods}  # a long name on two lines
    width = 0.3 + 0.068 * max(len(line) for m in methods for line in names[m].splitlines())  # inches
    fig, axes = plt.subplots(
        len(envs), 1, figsize=(9.0, sum(heights)), squeeze=False, gridspec_kw={"height_ratios": heights}
    )
    for ax, env_id in zip(axes.ravel(), envs):
        rows = present[env_id]
        primary = index[(rows[0], env_id)].primary
        summaries = [index[(m, env_id)].metrics[primary] for m in rows]
        means = [s["mean"] or 0.0 for s in summaries]
        errs = [s["stderr"] or 0.0 for s in summaries]
        y = range(len(rows))
        ax.barh(y, means, xerr=errs, color=[f"C{methods.index(m) % 10}" for m in rows], capsize=3)
        ax.set_yticks(y, [names[m] for m in rows], fontsize=8)
        ax.invert_yaxis()  # the table's order, top to bottom
        if _unit_range(means, errs):
            ax.set_xlim(0.0, 1.0)
        else:
            span = max([abs(m) + e for m, e in zip(means, errs)] + [1e-12])
            ax.set_xlim(min(0.0, min(means)) * 1.1, span * 1.05)
        at_right = blended_transform_factory(ax.transAxes, ax.transData)  # x in axes units, y in rows
        for i, s in enumerate(summaries):  # the value beside the axis, so a zero bar reads "0"
            ax.text(1.01, i, mean_se(s["mean"], s["stderr"]), va="center", fontsize=8, transform=at_right)
        up = index[(rows[0], env_id)].directions.get(primary, True)
        ax.set_title(
            f"{env_id}: {_label(entries, env_id, primary)} ({'higher' if up else 'lower'} is better)",
            fontsize=10,
            loc="left",
        )
        ax.tick_params(axis="x", labelsize=8)
    fig.subplots_adjust(left=width / 9.0, right=0.84, top=1 - 0.35 / sum(heights), bottom=0.3 / sum(heights))
    fig.subplots_adjust(hspace=0.9 / (sum(heights) / len(envs)))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_path(path, keep_suffix=True) as tmp:
            fig.savefig(tmp, dpi=100)
    finally:
        plt.close(fig)
    return path


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, text)


def write_leaderboard(
    results: Sequence[str | Path],
    markdown: str | Path | None = None,
    csv_path: str | Path | None = None,
    figure: str | Path | None = None,
    title: str = "Leaderboard",
    keep: Sequence[str | Path] | None = None,
) -> str:
    """Aggregate `results` and write whichever outputs are given; return the Markdown."""
    entries = load_entries(results, keep)
    if not entries:
        raise LeaderboardError(
            "leaderboard: no result files given; pass the JSON files `pomdp-bench score --out` wrote."
        )
    md = to_markdown(entries)
    if markdown is not None:
        intro = (
            f"# {title}\n\nGenerated by `pomdp-bench leaderboard` from {len(entries)} result file(s); "
            f"each cell is mean ± standard error over the test episodes.\n\n"
        )
        rel = os.path.relpath(Path(figure), Path(markdown).parent) if figure is not None else None
        fig_line = f"![leaderboard]({rel})\n\n" if rel is not None else ""
        _write(Path(markdown), intro + fig_line + md)
    if csv_path is not None:
        _write(Path(csv_path), to_csv(entries))
    if figure is not None:
        to_figure(entries, figure)
    return md
