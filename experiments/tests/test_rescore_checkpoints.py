"""experiments/rescore_checkpoints.py: each score file maps to its card's checkpoint and its own scoring options."""

from __future__ import annotations

import json
from pathlib import Path

import rescore_checkpoints as rescore


def test_every_score_file_of_a_card_finds_the_card_checkpoint():
    cards = sorted(rescore.CHECKPOINTS.glob("*.json"))
    assert cards
    for card in cards:
        name = card.stem
        for score in [rescore.RESULTS / f"{name}-500.json", rescore.RESULTS / "hidden" / f"{name}-secret-200.json"]:
            if score.exists():
                assert rescore.checkpoint_of(score) == rescore.CHECKPOINTS / f"{name}.pt"
    assert rescore.checkpoint_of(rescore.RESULTS / "reference-9x9-random-500.json") is None


def test_the_command_repeats_the_files_own_options(tmp_path: Path):
    public = rescore.RESULTS / "memorymaze2d-9x9-ssm-x0-500.json"
    data = json.loads(public.read_text())
    cmd = rescore.score_command(
        public, Path("baselines/checkpoints/memorymaze2d-9x9-ssm-x0.pt"), tmp_path / "o.json", None
    )
    assert cmd[2] == data["env_id"] and cmd[cmd.index("--episodes") + 1] == "500"
    assert cmd[cmd.index("--label") + 1] == data["label"] and "--secret-seed-file" not in cmd
    hidden = rescore.RESULTS / "hidden" / "memorymaze2d-9x9-ssm-x0-secret-200.json"
    cmd = rescore.score_command(hidden, Path("x.pt"), tmp_path / "o.json", tmp_path / "secret")
    assert cmd[cmd.index("--secret-seed-file") + 1] == str(tmp_path / "secret")
    assert cmd[cmd.index("--episodes") + 1] == "200"


def test_differences_name_what_changed():
    old = {"metrics": {"success": {"mean": 0.5, "stderr": 0.1, "n": 2}}, "episodes": [{"a": 1}, {"a": 2}]}
    assert rescore.differences(old, json.loads(json.dumps(old))) == []
    new = {"metrics": {"success": {"mean": 0.4, "stderr": 0.1, "n": 2}}, "episodes": [{"a": 1}, {"a": 3}]}
    diffs = rescore.differences(old, new)
    assert any(d.startswith("success:") for d in diffs) and "1 of 2 differ" in diffs[-1]


def test_a_card_takes_its_public_score_files_numbers(tmp_path: Path, monkeypatch):
    checkpoints, results = tmp_path, tmp_path / "results"
    results.mkdir()
    card = {"sha256": "ab", "score_command": "pomdp-bench score X --episodes 3 --seed 0", "first_episodes": [{}]}
    (checkpoints / "m.json").write_text(json.dumps({**card, "metrics": {"success": {"mean": 0.1}}}))
    episodes = [{"seed": i, "metrics": {"success": float(i)}} for i in range(3)]
    score = {"checkpoint_sha256": "ab", "metrics": {"success": {"mean": 0.2}}, "episodes": episodes}
    (results / "m-3.json").write_text(json.dumps(score))
    monkeypatch.setattr(rescore, "CHECKPOINTS", checkpoints)
    monkeypatch.setattr(rescore, "RESULTS", results)
    assert rescore.refresh_cards() == 1
    new = json.loads((checkpoints / "m.json").read_text())
    assert new["metrics"] == score["metrics"] and new["first_episodes"] == [episodes[0]]
    assert rescore.refresh_cards() == 0  # nothing left to change
    (results / "m-3.json").write_text(json.dumps({**score, "checkpoint_sha256": "cd"}))
    assert rescore.refresh_cards() == 0  # another checkpoint's file is not taken
