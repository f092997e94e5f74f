import pytest

from pomdp_plan_bench.errors import SplitLeak
from pomdp_plan_bench.scoring.harness import ScoreConfig, score
from pomdp_plan_bench.scoring.splits import check_test_split_unused

CARD = """
dataset_id = "pomdp-plan-bench/{name}-v0"
env_id = "{env}"
split = "{role}"
num_episodes = 4
episode_length = 10
expert = "default"
seed = 0
format_version = 1
env_version = 0

[env_kwargs]
size = 9
split = "{collected}"
"""


def _card(folder, name, env="MemoryMaze2D-9x9-v2", role="train", collected="train"):
    (folder / f"{name}.toml").write_text(CARD.format(name=name, env=env, role=role, collected=collected))


def test_no_folder_and_clean_cards_pass(tmp_path):
    check_test_split_unused("MemoryMaze2D-9x9-v2", directory=tmp_path / "absent")
    _card(tmp_path, "maze-train")
    _card(tmp_path, "maze-test", role="test", collected="test")  # a test dataset is fine
    check_test_split_unused("MemoryMaze2D-9x9-v2", directory=tmp_path)


@pytest.mark.parametrize("content", [b"x = = [", b"split = '\xff\xfe'"])
def test_an_unreadable_card_is_an_error_naming_it_never_a_skipped_check(tmp_path, content):
    from pomdp_plan_bench.errors import DatasetCardError

    _card(tmp_path, "maze-leak", collected="test")
    (tmp_path / "aa-broken.toml").write_bytes(content)  # sorts first: it must not hide the leak silently
    with pytest.raises(DatasetCardError, match="aa-broken.toml"):
        check_test_split_unused("MemoryMaze2D-9x9-v2", directory=tmp_path)


def test_training_card_on_the_test_split_is_an_error(tmp_path):
    _card(tmp_path, "maze-leak", collected="test")
    with pytest.raises(SplitLeak, match="maze-leak.*split='test'"):
        check_test_split_unused("MemoryMaze2D-9x9-v2", directory=tmp_path)
    check_test_split_unused("SMNIST-v0", directory=tmp_path)  # another env is not affected


def test_named_dataset_must_not_be_the_test_set(tmp_path):
    _card(tmp_path, "maze-test", role="test", collected="test")
    with pytest.raises(SplitLeak, match="names the test dataset"):
        check_test_split_unused("MemoryMaze2D-9x9-v2", dataset_id="pomdp-plan-bench/maze-test-v0", directory=tmp_path)


def test_score_refuses_a_leak(tmp_path, monkeypatch):
    _card(tmp_path, "maze-leak", collected="test")
    monkeypatch.setenv("POMDP_BENCH_CARDS", str(tmp_path))
    with pytest.raises(SplitLeak):
        score(ScoreConfig(env_id="MemoryMaze2D-9x9-v2", agent="random", episodes=1))


def test_dataset_of_another_env_version_is_refused(tmp_path):
    from pomdp_plan_bench.errors import EnvVersionMismatch
    from pomdp_plan_bench.scoring.splits import check_dataset_version, check_same_version

    _card(tmp_path, "maze-old", env="MemoryMaze2D-9x9-v7")
    with pytest.raises(EnvVersionMismatch, match="MemoryMaze2D-9x9-v7.*MemoryMaze2D-9x9-v2"):
        check_dataset_version("MemoryMaze2D-9x9-v2", "maze-old", tmp_path)
    _card(tmp_path, "maze-now")
    check_dataset_version("MemoryMaze2D-9x9-v2", "maze-now", tmp_path)
    check_dataset_version("MemoryMaze2D-9x9-v2", None, tmp_path)
    check_same_version("MemoryMaze2D-9x9-v2", "SMNIST-v3", "x")  # another env: not a version clash
