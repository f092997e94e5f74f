import h5py
import pytest

from pomdp_plan_bench.data import (
    collect,
    dataset_dir,
    find_card,
    list_cards,
    load,
    verify,
)
from pomdp_plan_bench.errors import DatasetVerificationError, DataSourceError


def _check(report, name):
    return next(c for c in report.checks if c.name == name)


def test_clean_dataset_verifies(minari_root, cards):
    collect(find_card("fake-train"), progress=False)
    collect(find_card("fake-test"), progress=False)
    report = verify(find_card("fake-train"))
    assert report.ok, report.checks
    report.raise_if_failed()
    assert load("fake-train", verify=True).total_episodes == 10
    assert "levels disjoint" in _check(report, "splits").detail


def test_corrupted_file_is_caught(minari_root, cards):
    card = find_card("fake-test")
    collect(card, progress=False)
    main = dataset_dir(card.dataset_id) / "data" / "main_data.hdf5"
    raw = bytearray(main.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    main.write_bytes(bytes(raw))
    report = verify(card)
    assert not report.ok and not _check(report, "checksum (build)").ok
    with pytest.raises(DatasetVerificationError, match="checksum \\(build\\)"):
        load("fake-test", verify=True)


def test_out_of_space_values_are_caught(minari_root, cards):
    card = find_card("fake-test")
    collect(card, progress=False)
    main = dataset_dir(card.dataset_id) / "data" / "main_data.hdf5"
    with h5py.File(main, "a") as f:
        f["episode_1/actions"][3] = 7  # Discrete(2)
    report = verify(card)
    assert "episode_1/actions: 1 values outside [0, 2)" in _check(report, "episodes and spaces").detail


def test_broken_episode_boundary_is_caught(minari_root, cards):
    card = find_card("fake-test")
    collect(card, progress=False)
    main = dataset_dir(card.dataset_id) / "data" / "main_data.hdf5"
    with h5py.File(main, "a") as f:
        f["episode_0/truncations"][5] = True
    assert "episode_0: the episode must end" in _check(verify(card), "episodes and spaces").detail


def test_canonical_checksum_mismatch(minari_root, cards):
    card = find_card("fake-test")
    collect(card, progress=False)
    text = card.path.read_text().replace('sha256 = ""', f'sha256 = "{"0" * 64}"')
    card.path.write_text(text)
    report = verify(find_card("fake-test"))
    assert not _check(report, "checksum (card)").ok and _check(report, "checksum (build)").ok


def test_split_overlap_is_caught(minari_root, cards):
    # A "test" card that plays the train split's levels overlaps the train card.
    text = (
        (cards / "fake-test.toml").read_text().replace('[env_kwargs]\nsplit = "test"', '[env_kwargs]\nsplit = "train"')
    )
    (cards / "fake-test.toml").write_text(text)
    report = verify_after_build(["fake-train", "fake-test"])
    detail = _check(report, "splits").detail
    assert not report.ok and "shared seeds" in detail and "shares" in detail


def verify_after_build(names):
    for name in names:
        collect(find_card(name), progress=False)
    return verify(find_card(names[0]), list_cards())


def test_not_built(minari_root, cards):
    with pytest.raises(DataSourceError, match="pomdp-bench collect fake-test"):
        verify(find_card("fake-test"))


def test_card_count_mismatch_is_caught(minari_root, cards):
    card = find_card("fake-test")
    collect(card, progress=False)
    card.path.write_text(card.path.read_text().replace("num_episodes = 3", "num_episodes = 4"))
    report = verify(find_card("fake-test"))
    assert not _check(report, "counts").ok and "4 episodes in the card" in _check(report, "counts").detail
