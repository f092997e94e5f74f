"""`pomdp-bench quickstart --tiny` runs the whole pipeline: dataset, training, scoring, leaderboard."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from training_fixtures import minari_session_root  # noqa: F401
from typer.testing import CliRunner

from pomdiffuser.quickstart import AGENT, LABEL, REFERENCES, quickstart_config
from pomdp_plan_bench.cli import app


def test_quickstart_tiny_runs_end_to_end(tmp_path, minari_session_root):
    out = tmp_path / "qs"
    result = CliRunner().invoke(app, ["quickstart", "--tiny", "--out", str(out)])
    assert result.exit_code == 0, result.output
    for name in (*REFERENCES, LABEL):
        assert f"`{name}`" in result.output
    assert (out / "leaderboard.png").stat().st_size > 0 and (out / "leaderboard.md").exists()
    assert (out / "train" / "model.pt").exists()
    scored = json.loads((out / "results" / "pomdiffuser_agent_load.json").read_text())
    assert scored["agent"] == AGENT and len(scored["episodes"]) == 3 and scored["failed"] == 0


def test_quickstart_budget_options_reach_the_config(tmp_path):
    config = quickstart_config(tmp_path, minutes=3.5, steps=40)
    cfg = config.experiment
    assert config.run.max_minutes == 3.5 and cfg.train.steps == 40 and cfg.train.warmup_steps == 4
    assert cfg.data.dataset == "memorymaze2d-9x9-mini" and cfg.model.memory == "ssm"
    assert config.run.out_dir_for(cfg.name) == tmp_path / "train"
