import sys
from pathlib import Path

import gymnasium
import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))  # so the fake env's entry point "data_fakes:..." imports, in workers too

from data_fakes import FAKE_CARD  # noqa: E402 (importable only after the sys.path line above)

if "FakeCorridor-v0" not in gymnasium.registry:
    gymnasium.register("FakeCorridor-v0", entry_point="data_fakes:FakeCorridorEnv")


@pytest.fixture
def minari_root(tmp_path, monkeypatch):
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


@pytest.fixture
def cards(tmp_path, monkeypatch):
    """A cards folder with a train card (10 episodes) and a test card (3 episodes)."""
    folder = tmp_path / "cards"
    folder.mkdir()
    (folder / "fake-train.toml").write_text(
        FAKE_CARD.format(split="train", num_episodes=10, episode_length=40, seed=0, shard_size=3)
    )
    (folder / "fake-test.toml").write_text(
        FAKE_CARD.format(split="test", num_episodes=3, episode_length=30, seed=0, shard_size=2)
    )
    monkeypatch.setenv("POMDP_BENCH_CARDS", str(folder))
    return folder
