"""Re-render docs/leaderboard.md and docs/leaderboard.png from the shipped board.

The page is `pomdp-bench leaderboard`'s board (`pomdp_plan_bench.scoring.board`): the trained rows
first (baselines/checkpoints/results/*.json, the figure drawn from them), then the reference rows
(docs/leaderboard.csv, the long-format export of the reference runs' result files, which are not
committed). The hand-written text of each section, above its GENERATED line, is kept.
Seconds, no scoring: ``python docs/scripts/leaderboard_page.py``.
"""

from __future__ import annotations

from pathlib import Path

from pomdp_plan_bench.scoring.board import shipped_board
from pomdp_plan_bench.scoring.leaderboard import to_figure, to_markdown

ROOT = Path(__file__).resolve().parents[2]
PAGE, FIGURE = ROOT / "docs" / "leaderboard.md", ROOT / "docs" / "leaderboard.png"
MARKS = {"trained": "## Trained baselines", "reference": "## Reference agents"}
GENERATED = "<!-- leaderboard_page.py writes the tables below -->"


def hand_written(page: str, mark: str) -> str:
    """The text from `mark` to its section's GENERATED line (or to the next section)."""
    section = page.split(mark, 1)[1].split("\n## ", 1)[0]
    return mark + section.split(GENERATED, 1)[0].rstrip() + "\n\n"


def render(page: str, figure: Path | None = FIGURE) -> str:
    """The page with its generated tables rewritten (and the figure drawn, unless `figure` is None)."""
    intro = page.split("\n## ", 1)[0].rstrip() + "\n\n"  # the title and the provenance lines
    trained, reference = shipped_board()
    if figure is not None:
        to_figure(trained.entries, figure, trained_first=True)
    out = [intro]
    for section in (trained, reference):
        out.append(hand_written(page, MARKS[section.name]) + GENERATED + "\n\n")
        if section.name == "trained":
            out.append(f"![leaderboard]({FIGURE.name})\n\n")
        out.append(to_markdown(section.entries, trained_first=True).replace("### ", "#### "))
        out.append("\n")
    return "".join(out).rstrip() + "\n"


def main() -> None:
    """Rewrite the page's generated tables and the figure, keeping its hand-written text."""
    PAGE.write_text(render(PAGE.read_text()))
    print(f"wrote {PAGE.relative_to(ROOT)} and {FIGURE.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
