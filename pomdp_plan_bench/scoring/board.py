"""The shipped board: the trained baselines' score files first, the reference agents' results after.

`pomdp-bench leaderboard` with no files prints it. Its two sections are the two sources the docs'
leaderboard page is generated from:

* **trained**: every score file of `baselines/checkpoints/results/` (the shipped checkpoints, and
  the reference agents scored on the same 500 or 160 episodes), checked as any result file is (one
  scored on an id that is not registered is refused, as `pomdp-bench leaderboard FILE` refuses it);
  the trained methods' rows first, the reference agents' rows after them;
* **reference**: the reference agents on the first 100 test episodes of every registered id
  (`docs/leaderboard.csv`, the long-format export of their runs).

An installed wheel reads the copies packed into it (`pomdp_plan_bench.resources`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from pomdp_plan_bench.errors import InvalidArgument, LeaderboardError
from pomdp_plan_bench.resources import shipped
from pomdp_plan_bench.scoring.leaderboard import (
    Entry,
    _envs,
    _methods,
    entries_from_csv,
    load_entries,
    to_csv,
    to_markdown,
    to_text,
)

FORMATS: tuple[str, ...] = ("text", "md", "csv", "json")


@dataclass(frozen=True)
class BoardSection:
    """One section of the board: its key, its heading and its entries."""

    name: str  # "trained" | "reference"
    title: str
    entries: list[Entry]


def shipped_board(results_dir: str | Path | None = None, reference_csv: str | Path | None = None) -> list[BoardSection]:
    """The trained section (the score files of `results_dir`), then the reference section (the rows
    of `reference_csv`); both default to the shipped files."""
    results = Path(results_dir) if results_dir is not None else shipped("results")
    references = Path(reference_csv) if reference_csv is not None else shipped("leaderboard.csv")
    files = sorted(results.glob("*.json")) if results.is_dir() else []
    if not files or not references.is_file():
        raise LeaderboardError(
            f"the shipped board needs the score files in {results} and the reference results {references}; "
            "run from a clone of the repository or an installed wheel, or pass result files: "
            "pomdp-bench leaderboard FILE.json ..."
        )
    return [
        BoardSection(
            "trained",
            "Trained baselines (shipped checkpoints; reference agents on the same episodes after)",
            load_entries(files),
        ),
        BoardSection(
            "reference", "Reference agents (the first 100 test episodes of every id)", entries_from_csv(references)
        ),
    ]


def check_format(fmt: str) -> str:
    """`fmt` if it is one of FORMATS, else InvalidArgument naming them."""
    if fmt not in FORMATS:
        raise InvalidArgument(f"--format {fmt!r} is not one of {', '.join(FORMATS)}; pick one of them.")
    return fmt


def render_sections(sections: list[BoardSection], fmt: str) -> str:
    """The sections in `fmt`: text (for a terminal), md, csv (long format, a `section` column first)
    or json (a list of sections, each a list of entries)."""
    check_format(fmt)
    if fmt == "json":
        return json.dumps([_section_json(s) for s in sections], indent=1) + "\n"
    if fmt == "csv":
        parts = []
        for i, s in enumerate(sections):
            lines = to_csv(s.entries, trained_first=True).splitlines()
            head, rows = lines[0], lines[1:]
            parts += ([f"section,{head}"] if i == 0 else []) + [f"{s.name},{row}" for row in rows]
        return "\n".join(parts) + "\n"
    md = "\n".join(f"## {s.title}\n\n" + to_markdown(s.entries, trained_first=True) for s in sections)
    return md if fmt == "md" else to_text(md)


def _section_json(section: BoardSection) -> dict:
    order = {m: i for i, m in enumerate(_methods(section.entries, trained_first=True))}
    envs = {e: i for i, e in enumerate(_envs(section.entries))}
    rows = sorted(section.entries, key=lambda e: (envs[e.env_id], order[e.method]))
    return {
        "section": section.name,
        "title": section.title,
        "entries": [
            {
                "method": e.method,
                "env_id": e.env_id,
                "primary_metric": e.primary,
                "metrics": e.metrics,
                "normalized_score": e.normalized,
                "episodes": e.episodes,
                "failed": e.failed,
                "protocol": e.protocol,
                "source": Path(e.source).name,
            }
            for e in rows
        ],
    }
