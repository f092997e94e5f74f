import pytest
from data_fakes import FAKE_CARD

from pomdp_plan_bench.data.cards import (
    find_card,
    list_cards,
    parse_card,
    update_card_checksum,
)
from pomdp_plan_bench.errors import DatasetCardError


def _card(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_parse_fake_card(cards):
    card = find_card("fake-train")
    assert card.dataset_id == "pomdp-plan-bench-test/fakecorridor/expert-train-v0"
    assert (card.num_episodes, card.episode_length, card.shard_size, card.num_shards) == (10, 40, 3, 4)
    assert list(card.shard_range(3)) == [9]
    assert find_card(card.dataset_id) == card
    assert [c.name for c in list_cards()] == ["fake-test", "fake-train"]


def test_missing_field_is_named(tmp_path):
    text = FAKE_CARD.format(split="train", num_episodes=2, episode_length=5, seed=0, shard_size=1)
    path = _card(tmp_path, "\n".join(l for l in text.splitlines() if not l.startswith("num_episodes")))
    with pytest.raises(DatasetCardError, match="num_episodes"):
        parse_card(path)


def test_unknown_env_id_is_named(tmp_path):
    text = FAKE_CARD.format(split="train", num_episodes=2, episode_length=5, seed=0, shard_size=1)
    path = _card(tmp_path, text.replace('"FakeCorridor-v0"', '"NoSuchEnv-v0"'))
    with pytest.raises(DatasetCardError, match="NoSuchEnv-v0.*pomdp-bench list"):
        parse_card(path)


@pytest.mark.parametrize(
    "old,new,match",
    [
        ('split = "train"', 'split = "training"', "split='training'"),
        ("num_episodes = 2", "num_episodes = 0", "num_episodes=0"),
        ("seed = 0", "seed = true", "seed=True"),
        ("format_version = 1", "format_version = 9", "format_version=9"),
        ("env_version = 0", "env_version = 3", "env_version=3"),
        ('expert = "default"', 'expert = "bfs"', "expert='bfs'"),
        ("shard_size = 1", "shard_size = 1\nbogus = 3", "unknown field.*bogus"),
        ("[env_kwargs]", '[env_kwargs]\nmode = "plan"', "mode"),
    ],
)
def test_bad_values_are_named(tmp_path, old, new, match):
    text = FAKE_CARD.format(split="train", num_episodes=2, episode_length=5, seed=0, shard_size=1)
    assert old in text
    with pytest.raises(DatasetCardError, match=match):
        parse_card(_card(tmp_path, text.replace(old, new, 1)))


def test_not_toml_and_unknown_name(tmp_path, cards):
    with pytest.raises(DatasetCardError, match="not valid TOML"):
        parse_card(_card(tmp_path, "dataset_id = = 3"))
    with pytest.raises(DatasetCardError, match="no dataset card named.*fake-train"):
        find_card("nope")


def test_update_card_keeps_comments(cards):
    card = find_card("fake-train")
    update_card_checksum(card, "ab" * 32, 1234)
    again = find_card("fake-train")
    assert (again.sha256, again.size_bytes) == ("ab" * 32, 1234)
    assert card.path.read_text().startswith("# A tiny card")


def test_repository_cards_parse():
    # Every shipped card (datasets/*.toml) is valid and names a registered env.
    names = {c.name for c in list_cards()}
    assert "memorymaze2d-9x9-mini" in names
    ids = [c.dataset_id for c in list_cards()]
    assert len(ids) == len(set(ids))


def test_subset_card_shares_the_first_shards(cards):
    card = find_card("fake-train")
    sub = card.subset(4)
    assert sub.dataset_id == "pomdp-plan-bench-test/fakecorridor/expert-train-first4-v0"
    assert (sub.num_episodes, sub.num_shards, list(sub.shard_range(1))) == (4, 2, [3])
    with pytest.raises(DatasetCardError, match="subset"):
        card.subset(11)


@pytest.mark.parametrize(
    "old,new,match",
    [
        ("num_episodes = 2", "num_episodes = 100000000000000000000000", "num_episodes="),
        ("episode_length = 5", "episode_length = 1000000000", "episode_length=1000000000"),
        ("seed = 0", "seed = 9223372036854775807", "seed=9223372036854775807"),
    ],
)
def test_collect_refuses_unbounded_card_numbers_in_one_line(cards, old, new, match):
    from typer.testing import CliRunner

    from pomdp_plan_bench.cli import app

    text = FAKE_CARD.format(split="train", num_episodes=2, episode_length=5, seed=0, shard_size=1)
    assert old in text
    (cards / "huge.toml").write_text(text.replace(old, new, 1).replace("expert-train-v0", "expert-huge-v0"))
    res = CliRunner().invoke(app, ["collect", "huge"])
    assert res.exit_code == 2 and "Traceback" not in res.output, res.output
    assert len(res.output.strip().splitlines()) == 1 and match in res.output, res.output
