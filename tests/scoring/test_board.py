"""`pomdp-bench leaderboard` with no files: the shipped board, trained rows first, in four formats."""

import csv
import io
import json

import pytest
from typer.testing import CliRunner

from pomdp_plan_bench.cli import app
from pomdp_plan_bench.errors import InvalidArgument, LeaderboardError
from pomdp_plan_bench.scoring.board import render_sections, shipped_board
from pomdp_plan_bench.scoring.leaderboard import _methods, _unit_range

REFERENCE_NAMES = ("random", "memoryless", "walker", "context-oracle", "oracle")


def is_reference(method: str) -> bool:
    """A reference agent's row: its name, or its name with a suffix ("walker (closed loop, k=1)")."""
    return method.split(" (")[0] in REFERENCE_NAMES


def trained_first(methods: list[str]) -> bool:
    """Whether no trained row follows a reference row."""
    flags = [is_reference(m) for m in methods]
    return flags == sorted(flags)


@pytest.fixture(scope="module")
def board():
    return shipped_board()


def test_the_trained_section_comes_first_and_its_reference_rows_last(board):
    trained, reference = board
    assert (trained.name, reference.name) == ("trained", "reference")
    methods = _methods(trained.entries, trained_first=True)
    assert trained_first(methods) and not is_reference(methods[0])
    assert all(is_reference(e.method) for e in reference.entries)


@pytest.mark.parametrize("fmt", ["text", "md", "csv", "json"])
def test_the_cli_prints_the_shipped_board_in_each_format(fmt):
    res = CliRunner().invoke(app, ["leaderboard", "--format", fmt])
    assert res.exit_code == 0, res.output
    out = res.output
    if fmt == "json":
        sections = json.loads(out)
        assert [s["section"] for s in sections] == ["trained", "reference"]
        for env in {e["env_id"] for e in sections[0]["entries"]}:
            assert trained_first([e["method"] for e in sections[0]["entries"] if e["env_id"] == env])
        assert not all(is_reference(e["method"]) for e in sections[0]["entries"])
    elif fmt == "csv":
        rows = list(csv.DictReader(io.StringIO(out)))
        assert rows[0]["section"] == "trained" and rows[-1]["section"] == "reference"
        for env in {r["env_id"] for r in rows}:
            assert trained_first([r["method"] for r in rows if r["section"] == "trained" and r["env_id"] == env])
    else:
        assert out.index("Trained baselines") < out.index("Reference agents")
        assert ("| `" in out) == (fmt == "md")


def test_the_default_format_is_text():
    res = CliRunner().invoke(app, ["leaderboard"])
    assert res.exit_code == 0 and res.output.startswith("Trained baselines") and "| `" not in res.output


def test_a_bad_format_and_a_missing_board_are_one_line_errors(tmp_path, board):
    with pytest.raises(InvalidArgument, match="text, md, csv, json"):
        render_sections(board, "html")
    with pytest.raises(LeaderboardError, match="pomdp-bench leaderboard FILE.json"):
        shipped_board(results_dir=tmp_path)
    res = CliRunner().invoke(app, ["leaderboard", "--format", "html"])
    assert res.exit_code == 2 and "error: --format 'html'" in res.output


def test_rates_are_drawn_on_the_unit_interval():
    assert _unit_range([0.2, 1.0], [0.01, 0.0]) and not _unit_range([0.5, 1.4], [0.0, 0.0])


def test_the_docs_page_is_the_shipped_board_and_leads_with_the_trained_rows():
    import importlib.util
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "docs" / "scripts" / "leaderboard_page.py"
    spec = importlib.util.spec_from_file_location("leaderboard_page", script)
    page_module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(page_module)
    page = page_module.PAGE.read_text()
    assert page_module.render(page, figure=None) == page, "run python docs/scripts/leaderboard_page.py"
    assert page.index("## Trained baselines") < page.index("![leaderboard]") < page.index("## Reference agents")
    trained = page.split("## Trained baselines", 1)[1].split("## Reference agents", 1)[0]
    for table in trained.split("\n\n"):
        methods = [line.split("`")[1] for line in table.splitlines() if line.startswith("| `")]
        if "Normalized score" not in table and methods:
            assert trained_first(methods), methods


def test_given_files_print_in_the_format_asked(board):
    files = sorted({e.source for e in board[0].entries if e.method in ("random", "oracle")})[:2]
    res = CliRunner().invoke(app, ["leaderboard", *files, "--format", "json"])
    assert res.exit_code == 0, res.output
    (section,) = json.loads(res.output)
    assert {e["method"] for e in section["entries"]} <= {"random", "oracle"}
    assert CliRunner().invoke(app, ["leaderboard", *files]).output.lstrip().startswith("###")  # md, as before
