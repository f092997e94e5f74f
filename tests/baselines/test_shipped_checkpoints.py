"""Every checkpoint in baselines/checkpoints/ loads, matches its card, and replays its first scored episodes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pomdp_plan_bench.fileio import file_sha256
from pomdp_plan_bench.scoring.harness import ScoreConfig, score

ROOT = Path(__file__).resolve().parents[2]
CARDS = sorted((ROOT / "baselines" / "checkpoints").glob("*.json"))
# The episodes a card's row averages: 500 (the results page's protocol: each of 100 test maps or
# pairs five times); BlindColorMatching has 32 test configurations, each five times.
ROW_EPISODES = {"BlindColorMatching-v0": 160}


def test_checkpoints_are_shipped():
    assert CARDS, "baselines/checkpoints/ holds no checkpoint card"


@pytest.mark.parametrize("card_path", CARDS, ids=[c.stem for c in CARDS])
def test_a_shipped_checkpoint_reproduces_its_first_episodes(card_path):
    card = json.loads(card_path.read_text())
    checkpoint = ROOT / card["checkpoint"]
    assert checkpoint.is_file() and file_sha256(checkpoint) == card["sha256"], card["checkpoint"]
    assert checkpoint.stat().st_size < 8e6, "a shipped checkpoint stays small"
    first = card["first_episodes"]
    result = score(
        ScoreConfig(
            env_id=card["env_id"],
            agent="pomdiffuser.agent:load",
            checkpoint=str(checkpoint),
            episodes=len(first),
            seed=card["seed"],
            replan_every=card["replan_every"],
        )
    )
    # Metrics that average float32 model outputs (Maze MSE, SMNIST's MSE and PSNR) move in their last
    # digits with the CPU's kernels (AVX-512, AVX2, AMX: up to 3e-6 relative measured between two
    # machines), so every metric is compared to 1e-4 relative; a changed action moves a discrete one
    # (success, distance, return, pair accuracy, cubes placed) by far more than that.
    tol = {"rel": 1e-4, "abs": 1e-9}
    for want, got in zip(first, result.episodes):
        assert got.seed == want["seed"] and got.status == "ok"
        assert got.metrics == pytest.approx(want["metrics"], **tol), f"episode {got.seed}"
    need = ROW_EPISODES.get(card["env_id"], 500)
    assert card["metrics"] and all(m["n"] >= need for m in card["metrics"].values()), (
        f"a card's row has {need} episodes"
    )


@pytest.mark.parametrize("card_path", CARDS, ids=[c.stem for c in CARDS])
def test_a_card_train_command_builds_the_config_its_checkpoint_was_trained_with(card_path):
    import shlex

    import torch

    from pomdiffuser.train import configured, overrides, parser
    from pomdiffuser.training import read_config
    from pomdiffuser.training.config import config_from_mapping

    card = json.loads(card_path.read_text())
    first, *then = card["train_command"].split(" && ")
    words = shlex.split(first)
    assert words[:2] == ["pomdp-bench", "train"], card["train_command"]
    a = parser().parse_args(words[2:])
    built = configured(
        read_config(ROOT / a.config, a.sets),
        overrides(a.out, a.steps, a.minutes, a.device, a.seed, a.micro_batches, a.precision, a.compile),
        a.dataset,
    ).experiment.to_dict()
    saved = torch.load(ROOT / card["checkpoint"], map_location="cpu", weights_only=True)["experiment"]
    trained = config_from_mapping(saved).to_dict()
    # The run's name only says where it was written; a later step of the command (choosing the plan
    # selection on validation maps) writes the [plan] table, nothing else.
    ignored = {"name"} | ({"plan"} if then else set())
    for table in ("name", "data", "model", "train", "plan"):
        if table in ignored:
            continue
        want, got = trained[table], built[table]
        assert got == want, f"{card_path.name}: [{table}] of its train_command differs from its checkpoint's"


@pytest.mark.parametrize("card_path", CARDS, ids=[c.stem for c in CARDS])
def test_a_cards_score_files_scored_its_checkpoint(card_path):
    """Every result file of a card (public and hidden) pins the sha256 of the checkpoint it ships."""
    card = json.loads(card_path.read_text())
    results = ROOT / "baselines" / "checkpoints" / "results"
    files = sorted(results.glob(f"{card_path.stem}-[0-9]*.json")) + sorted(
        (results / "hidden").glob(f"{card_path.stem}-secret-*.json")
    )
    assert files, f"{card_path.name} has no score file"
    for path in files:
        assert json.loads(path.read_text())["checkpoint_sha256"] == card["sha256"], path.name
