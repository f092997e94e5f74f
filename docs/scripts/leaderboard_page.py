"""Re-render docs/leaderboard.md and docs/leaderboard.png in the current table and figure format.

The reference rows come from docs/leaderboard.csv (the long-format export of the reference runs'
result files, which are not committed), the trained rows from baselines/checkpoints/results/*.json.
Seconds, no scoring: ``python docs/scripts/leaderboard_page.py``.
"""

from __future__ import annotations

import csv
import re
from collections import defaultdict
from pathlib import Path

from pomdp_plan_bench.scoring.leaderboard import Entry, load_entries, to_figure, to_markdown
from pomdp_plan_bench.scoring.tasks import task_for

ROOT = Path(__file__).resolve().parents[2]
PAGE, FIGURE, CSV = (
    ROOT / "docs" / "leaderboard.md",
    ROOT / "docs" / "leaderboard.png",
    ROOT / "docs" / "leaderboard.csv",
)
TRAINED = sorted((ROOT / "baselines" / "checkpoints" / "results").glob("*.json"))
TRAINED_MARK = "## Trained baselines"


def entries_from_csv(path: Path) -> list[Entry]:
    """The leaderboard entries a CSV written by `to_csv` holds (no failed episodes: it does not record them)."""
    metrics: dict[tuple[str, str], dict] = defaultdict(dict)
    normalized: dict[tuple[str, str], float | None] = {}
    for row in csv.DictReader(path.open()):
        key = (row["method"], row["env_id"])
        metrics[key][row["metric"]] = {"mean": float(row["mean"]), "stderr": float(row["stderr"]), "n": int(row["n"])}
        normalized[key] = float(row["normalized_score"]) if row["normalized_score"] else None
    entries = []
    for (method, env_id), found in metrics.items():
        task = task_for(env_id)
        order = [m.name for m in task.metrics if m.name in found]  # the protocol's column order, as a result file has
        found = {name: found[name] for name in order}
        primary = task.primary
        entries.append(
            Entry(
                method=method,
                env_id=env_id,
                metrics=found,
                directions={m.name: m.higher_is_better for m in task.metrics},  # as a result file has
                primary=primary,
                normalized=normalized[(method, env_id)],
                episodes=found[primary]["n"],
                failed=0,
                source=str(path),
                family=task.name,
                title=task.title or task.name,
                labels={m.name: m.label for m in task.metrics},
            )
        )
    return entries


def main() -> None:
    """Rewrite the page's generated tables and the figure, keeping its hand-written text."""
    page = PAGE.read_text()
    head, trained = page.split(TRAINED_MARK, 1)
    intro = head.split("### ", 1)[0]  # the title, the provenance line and the figure
    entries = entries_from_csv(CSV)
    to_figure(entries, FIGURE)
    text = re.split(r"\n(?=#### |\| Method)", trained, maxsplit=1)[0] + "\n"  # the hand-written text only
    trained_md = to_markdown(load_entries(TRAINED)).replace("### ", "#### ")
    PAGE.write_text(intro + to_markdown(entries) + "\n" + TRAINED_MARK + text + trained_md)
    print(f"wrote {PAGE.relative_to(ROOT)} and {FIGURE.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
