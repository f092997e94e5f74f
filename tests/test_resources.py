"""The shipped files: each exists in the clone, the sdist's MANIFEST.in takes it, the clone reads it in place."""

from pathlib import Path

import pytest

from pomdp_plan_bench.resources import SHIPPED, installed_from_wheel, shipped

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_every_shipped_file_is_in_the_clone_and_the_sdist(name: str) -> None:
    source = SHIPPED[name]
    assert (ROOT / source).exists(), source
    manifest = (ROOT / "MANIFEST.in").read_text()
    assert any(
        line.split()[-2 if line.startswith("recursive-include") else -1] == source
        for line in manifest.splitlines()
        if line and not line.startswith("#")
    ), f"MANIFEST.in does not take {source}"


def test_a_clone_reads_the_shipped_files_where_they_live() -> None:
    assert not installed_from_wheel()
    assert shipped("datasets") == ROOT / "datasets" and shipped("results") == ROOT / "baselines/checkpoints/results"
    with pytest.raises(KeyError, match="not a shipped resource"):
        shipped("checkpoints")
