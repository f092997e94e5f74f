"""The generated tables of the docs (docs/scripts/hooks.py) follow the code and the cards."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

import pomdp_plan_bench  # noqa: F401
from pomdp_plan_bench.registration import ENTRIES

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "scripts" / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_dataset_cards_table_has_one_row_per_card(hooks, tmp_path: Path) -> None:
    card = (ROOT / "datasets" / "memorymaze2d-9x9-mini.toml").read_text()
    (tmp_path / "a-mini.toml").write_text(card)
    (tmp_path / "b.toml").write_text(card.replace("expert-mini-v0", "expert-b-v0"))
    table = hooks.dataset_cards_table(tmp_path)
    rows = [line for line in table.splitlines() if line.startswith("| `")]
    assert [r.split("|")[1].strip() for r in rows] == ["`a-mini`", "`b`"]
    assert "(v0)" in rows[0] and "64 x 1,000" in rows[0]
    assert "No dataset cards" in hooks.dataset_cards_table(tmp_path / "none")


def test_env_ids_table_lists_the_registered_ids(hooks) -> None:
    table = hooks.env_ids_table("SMNIST")
    want = [e.id for e in ENTRIES if e.id.startswith("SMNIST")]
    assert want and all(f"`{i}`" in table for i in want)
    assert "MemoryMaze2D" not in table


def test_reference_scores_table_follows_the_stored_scores(hooks, monkeypatch) -> None:
    from pomdp_plan_bench.scoring import references

    monkeypatch.setattr(references, "REFERENCE_SCORES", {})
    assert "No reference scores" in hooks.reference_scores_table("SMNIST")
    monkeypatch.setattr(
        references, "REFERENCE_SCORES", {"SMNIST-v0": {"oracle": {"mse": 0.0}, "random": {"mse": 1.25}}}
    )
    table = hooks.reference_scores_table("SMNIST")
    assert table.splitlines()[0].startswith("| id | agent | episodes | MSE (lower is better) |")
    assert "| `SMNIST-v0` | random | 100 | 1.25 | - | - |" in table


def test_expand_replaces_markers_and_refuses_unknown_ones(hooks) -> None:
    page = "# t\n\n<!-- generated: env-ids BlindColorMatching -->\n\ntext\n"
    out = hooks.expand(page)
    assert "generated:" not in out and "`BlindColorMatching-MDP-v0`" in out
    with pytest.raises(ValueError, match="unknown generated table"):
        hooks.expand("<!-- generated: nonsense -->\n")


def test_baseline_configs_table_gives_the_reproducing_commands(hooks, tmp_path: Path) -> None:
    (tmp_path / "x.toml").write_text(
        'name = "x"\n[data]\ndataset = "memorymaze2d-9x9"\nepisodes = 8\n'
        '[model]\nkind = "pomdiffuser"\nmemory = "gru"\n[train]\nsteps = 10\n'
    )
    table = hooks.baseline_configs_table(tmp_path)
    (row,) = [line for line in table.splitlines() if line.startswith("| `x`")]
    assert "pomdiffuser, memory gru" in row and "(first 8 episodes)" in row and "10 steps" in row
    assert "pomdp-bench score MemoryMaze2D-9x9-v2 --agent pomdiffuser.agent:load --checkpoint runs/x/model.pt" in row
    assert "No baseline configs" in hooks.baseline_configs_table(tmp_path / "none")
