"""A third party adds a task from their own package (tests/scoring/plugin/toy_task.py, outside
pomdp_plan_bench) with one registration call; `score` and `leaderboard` work on it unchanged."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from pomdp_plan_bench.cli import app

PLUGIN = Path(__file__).parent / "plugin"


def test_a_plugin_task_is_scored_and_ranked_through_the_cli(tmp_path, monkeypatch, no_cards):
    monkeypatch.syspath_prepend(str(PLUGIN))
    runner = CliRunner()
    paths = []
    for agent in ("context-oracle", "memoryless", "random"):
        out = tmp_path / f"{agent}.json"
        res = runner.invoke(
            app, ["score", "toy_task:ToyCount-v0", "--agent", agent, "--episodes", "12", "--out", str(out)]
        )
        assert res.exit_code == 0, res.output
        paths.append(out)
    results = {p.stem: json.loads(p.read_text()) for p in paths}
    assert results["context-oracle"]["metrics"]["accuracy"]["mean"] == 1.0  # its spec's context-oracle
    assert results["memoryless"]["metrics"]["accuracy"]["mean"] < 1.0
    assert results["random"]["task"] == "toycount" and results["random"]["env_import"] == "toy_task:ToyCount-v0"
    res = runner.invoke(app, ["leaderboard", *map(str, paths), "--markdown", str(tmp_path / "lb.md")])
    assert res.exit_code == 0, res.output
    assert "### Toy counting" in res.output and "| Method | Accuracy (↑) |" in res.output
    assert "`context-oracle` | 1 ± 0" in res.output
