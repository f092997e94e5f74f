"""What a new user meets first in the data commands: the `datasets list` header, the not-built message."""

import pytest
from typer.testing import CliRunner

import pomdp_plan_bench.data as D
from pomdp_plan_bench.cli import app
from pomdp_plan_bench.errors import DataSourceError

CARD = "memorymaze2d-9x9"  # a full (not -mini) card of the shipped cards


def test_datasets_list_starts_with_a_header_row(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    out = CliRunner().invoke(app, ["datasets", "list"])
    assert out.exit_code == 0, out.output
    header, first = out.output.splitlines()[:2]
    assert header.split()[:3] == ["card", "dataset", "id"] and header.endswith("built here")
    assert first.index(first.split()[1]) == header.index("dataset id")  # the columns line up


def test_an_unbuilt_dataset_names_pomdp_bench_collect_not_a_download(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    with pytest.raises(DataSourceError, match=f"pomdp-bench collect {CARD}") as info:
        D.load(CARD)
    assert "download=True cannot fetch them" in str(info.value)
    with pytest.raises(DataSourceError, match="pomdp-bench collect NAME"):
        D.load("pomdp-plan-bench/nothing/here-v0")
