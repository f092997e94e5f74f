"""The suite's file primitives: atomic writes leave the old file or the new one and never a temporary file."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from pomdp_plan_bench.errors import DatasetCardError, InvalidArgument
from pomdp_plan_bench.fileio import (
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    file_sha256,
    read_toml,
    temporary_sibling,
)


def test_atomic_write_replaces_the_file_and_leaves_nothing_else(tmp_path: Path) -> None:
    out = tmp_path / "result.json"
    assert atomic_write_text(out, "first") == out
    atomic_write_text(out, "second é")
    assert out.read_text(encoding="utf-8") == "second é"
    atomic_write_bytes(tmp_path / "blob.bin", b"\x00\x01")
    assert (tmp_path / "blob.bin").read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blob.bin", "result.json"]


def test_a_failed_write_keeps_the_old_file_and_removes_the_temporary(tmp_path: Path) -> None:
    out = tmp_path / "model.pt"
    out.write_text("old")
    with pytest.raises(RuntimeError, match="disk on fire"), atomic_path(out) as tmp:
        tmp.write_text("half a file")
        raise RuntimeError("disk on fire")
    assert out.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["model.pt"]
    with pytest.raises(KeyboardInterrupt), atomic_path(tmp_path / "new.pt") as tmp:
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert [p.name for p in tmp_path.iterdir()] == ["model.pt"]


def test_a_block_that_writes_nothing_fails_without_touching_the_target(tmp_path: Path) -> None:
    out = tmp_path / "x.txt"
    out.write_text("old")
    with pytest.raises(FileNotFoundError), atomic_path(out):
        pass
    assert out.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["x.txt"]


def test_a_folder_target_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    with pytest.raises(InvalidArgument, match="is a folder"):
        atomic_write_text(tmp_path, "x")
    assert list(tmp_path.iterdir()) == []


def test_temporary_names_are_hidden_unique_and_can_keep_the_suffix(tmp_path: Path) -> None:
    out = tmp_path / "board.png"
    a, b = temporary_sibling(out), temporary_sibling(out)
    assert a != b and a.parent == tmp_path and a.name.startswith(".board.png.") and a.name.endswith(".tmp")
    kept = temporary_sibling(out, keep_suffix=True)
    assert kept.name.startswith(".board.") and kept.suffix == ".png"
    with atomic_path(out, keep_suffix=True) as tmp:
        assert tmp.suffix == ".png"
        tmp.write_bytes(b"png")
    assert out.read_bytes() == b"png"


def test_file_sha256_of_a_file_and_of_a_folder(tmp_path: Path) -> None:
    (tmp_path / "d" / "sub").mkdir(parents=True)
    (tmp_path / "d" / "a").write_bytes(b"alpha")
    (tmp_path / "d" / "sub" / "b").write_bytes(b"beta")
    assert file_sha256(tmp_path / "d" / "a") == hashlib.sha256(b"alpha").hexdigest()
    expected = hashlib.sha256(b"a\0alpha" + b"sub/b\0beta").hexdigest()
    assert file_sha256(tmp_path / "d") == expected


def test_read_toml_maps_every_failure_to_the_given_error(tmp_path: Path) -> None:
    good = tmp_path / "good.toml"
    good.write_text('name = "x"\n')
    assert read_toml(good, DatasetCardError, "dataset card", missing="see the list") == {"name": "x"}
    bad = tmp_path / "bad.toml"
    bad.write_text("x = = 1\n")
    with pytest.raises(DatasetCardError, match=r"dataset card .*bad.toml is not valid TOML: .*; fix it or remove it"):
        read_toml(bad, DatasetCardError, "dataset card", missing="see the list", alternative="remove it")
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b'name = "\xe9"\n')
    with pytest.raises(DatasetCardError, match="is not UTF-8 text .*; save it as UTF-8[.]"):
        read_toml(latin, DatasetCardError, "dataset card", missing="see the list")
    with pytest.raises(DatasetCardError, match="does not exist; see the list[.]"):
        read_toml(tmp_path / "none.toml", DatasetCardError, "dataset card", missing="see the list")
    with pytest.raises(DatasetCardError, match="cannot be read"):
        read_toml(tmp_path, DatasetCardError, "dataset card", missing="see the list")
