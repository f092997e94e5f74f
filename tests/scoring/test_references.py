import pytest

from pomdp_plan_bench.registration import ENTRIES
from pomdp_plan_bench.scoring import normalized_score, reference_scores
from pomdp_plan_bench.scoring.compute_references import compute_reference_scores
from pomdp_plan_bench.scoring.references import REFERENCE_SCORES
from pomdp_plan_bench.scoring.tasks import task_for


@pytest.fixture(autouse=True)
def _no_cards(tmp_path, monkeypatch):
    monkeypatch.setenv("POMDP_BENCH_CARDS", str(tmp_path / "cards"))


def _assert_same(stored, computed):
    assert set(computed) == set(stored)
    for agent, metrics in stored.items():
        assert computed[agent] == pytest.approx(metrics, rel=1e-9, abs=1e-12), agent


def test_every_registered_env_has_reference_scores():
    for entry in ENTRIES:
        refs = reference_scores(entry.id)
        assert refs is not None, entry.id
        primary = task_for(entry.id).primary
        assert refs["random"][primary] != refs["oracle"][primary]


def test_maze_references_recompute():
    # All 100 reference episodes of the 9x9 maze: a few seconds, so it runs by default.
    _assert_same(REFERENCE_SCORES["MemoryMaze2D-9x9-v2"], compute_reference_scores("MemoryMaze2D-9x9-v2"))


@pytest.mark.parametrize("env_id", ["MemoryMaze2D-9x9-v2", "MemoryMaze2D-15x15-v1", "MemoryMaze2D-9x9-LongHorizon-v2"])
def test_the_context_oracle_solves_every_maze_episode(env_id):
    # the plan goal is drawn among the burn-in's cells, so the context suffices to reach it (docs/envs/maze.md)
    assert REFERENCE_SCORES[env_id]["context-oracle"]["success"] == 1.0


@pytest.mark.slow
@pytest.mark.parametrize("env_id", [e.id for e in ENTRIES if e.id != "MemoryMaze2D-9x9-v2"])
def test_all_references_recompute(env_id):
    _assert_same(REFERENCE_SCORES[env_id], compute_reference_scores(env_id, workers=2))


def test_normalized_score_ends_and_lookup():
    maze = "MemoryMaze2D-9x9-v2"
    refs = REFERENCE_SCORES[maze]
    assert normalized_score(maze, refs["random"]["success"]) == pytest.approx(0.0)
    assert normalized_score(maze, refs["oracle"]["success"]) == pytest.approx(100.0)
    assert reference_scores(f"pomdp_plan_bench:{maze}") is refs  # the module-prefixed id gymnasium.make takes
    # A lower-is-better metric: the oracle's MSE 0 is still 100, random's still 0.
    sm = REFERENCE_SCORES["SMNIST-v0"]
    assert normalized_score("SMNIST-v0", sm["oracle"]["mse"], "mse") == pytest.approx(100.0)
    assert normalized_score("SMNIST-v0", sm["random"]["mse"], "mse") == pytest.approx(0.0)
    # SMNIST's primary metric is pair identification, where the memoryless mean digit scores ~0.
    assert normalized_score("SMNIST-v0", sm["memoryless"]["pair_accuracy"]) < 5.0
    assert normalized_score("NoSuchEnv-v0", 1.0) is None
