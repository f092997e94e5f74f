"""The MNIST sources of SMNIST: the embedded subset and its cache, IDX folders, splits, errors."""

import gzip
import socket
from pathlib import Path

import numpy as np
import pytest

from pomdp_plan_bench.envs.smnist import mnist_source as ms
from pomdp_plan_bench.errors import DataSourceError, InvalidEnvArgument


@pytest.fixture(autouse=True)
def _fresh_memo():
    ms.clear_memo()
    yield
    ms.clear_memo()


def _write_tiny_mnist(folder: Path, n_train: int = 100, n_test: int = 20, gz: bool = True) -> None:
    rng = np.random.default_rng(0)
    folder.mkdir(parents=True, exist_ok=True)
    suffix = ".gz" if gz else ""
    for part, n in (("train", n_train), ("t10k", n_test)):
        ms.write_idx(folder / f"{part}-images-idx3-ubyte{suffix}", rng.integers(0, 256, (n, 28, 28)))
        ms.write_idx(folder / f"{part}-labels-idx1-ubyte{suffix}", np.arange(n) % 10)


def test_embedded_splits_are_stratified_disjoint_and_fixed():
    data = ms.load_mnist()
    assert data.pool_images.shape == (4000, 28, 28) and data.test_images.shape == (1000, 28, 28)
    assert np.bincount(data.test_labels).tolist() == [100] * 10
    train, val = ms.split_indices(data.pool_labels)
    assert len(np.intersect1d(train, val)) == 0 and len(train) + len(val) == 4000
    sizes = {s: len(ms.load_split(s)) for s in ms.SPLITS}
    assert sizes == {"train": 3600, "validation": 400, "test": 1000}
    assert np.bincount(ms.load_split("validation").labels).tolist() == [40] * 10
    # The split is a function of SPLIT_SEED only: a second parse gives the same digits.
    first = ms.load_split("test").images.copy()
    ms.clear_memo()
    np.testing.assert_array_equal(ms.load_split("test").images, first)


def test_embedded_digits_are_real_mnist_pixels():
    split = ms.load_split("train")
    assert split.images.dtype == np.uint8 and split.images.max() == 255
    # Real digits: mostly background, a few hundred ink pixels each, the border nearly empty.
    ink = (split.images > 0).sum(axis=(1, 2))
    assert 50 < np.median(ink) < 300
    assert split.images[:, 0, :].mean() < 1.0
    with pytest.raises(ValueError):
        split.images[0, 0, 0] = 1  # splits are read-only: envs share them


def test_cache_is_written_atomically_then_used(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    first = ms.load_mnist(cache_dir=cache)
    files = sorted(p.name for p in cache.iterdir())
    assert len(files) == 2 and all(f.endswith(".npy") for f in files)  # no temp file left behind
    ms.clear_memo()

    def no_parse(path):
        raise AssertionError("the CSV was parsed although a cache exists")

    monkeypatch.setattr(ms, "_parse_embedded_csv", no_parse)
    second = ms.load_mnist(cache_dir=cache)
    np.testing.assert_array_equal(first.pool_images, second.pool_images)
    np.testing.assert_array_equal(first.test_labels, second.test_labels)


def test_cache_dir_from_env_var_and_corrupt_cache_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv(ms.CACHE_DIR_ENV, str(tmp_path))
    assert ms.default_cache_dir() == tmp_path
    reference = ms.load_mnist()
    for p in tmp_path.iterdir():
        p.write_bytes(b"not a numpy file")
    ms.clear_memo()
    rebuilt = ms.load_mnist()
    np.testing.assert_array_equal(rebuilt.pool_images, reference.pool_images)
    assert all(np.load(p).size > 0 for p in tmp_path.iterdir())


def test_loading_needs_no_network(tmp_path, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("network access attempted")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)
    data = ms.load_mnist(cache_dir=tmp_path)  # a cold cache: parses the embedded CSV
    assert data.pool_images.shape[0] == 4000


@pytest.mark.parametrize("gz", [True, False])
def test_idx_folder_loads_with_standard_split(tmp_path, gz):
    _write_tiny_mnist(tmp_path, gz=gz)
    data = ms.load_mnist(tmp_path)
    assert data.pool_images.shape == (100, 28, 28) and data.test_images.shape == (20, 28, 28)
    assert data.source == f"idx:{tmp_path.resolve()}"
    assert len(ms.load_split("test", tmp_path)) == 20
    assert len(ms.load_split("validation", tmp_path)) == 10  # 10 % of each class of 10
    assert len(ms.load_split("train", tmp_path)) == 90


def test_idx_folder_from_env_var(tmp_path, monkeypatch):
    _write_tiny_mnist(tmp_path)
    monkeypatch.setenv(ms.MNIST_DIR_ENV, str(tmp_path))
    assert ms.load_mnist().source.startswith("idx:")


def test_idx_roundtrip(tmp_path):
    a = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4)
    for name in ("a-idx3-ubyte", "a-idx3-ubyte.gz"):
        ms.write_idx(tmp_path / name, a)
        np.testing.assert_array_equal(ms.read_idx(tmp_path / name, ndim=3), a)


def test_missing_folder_names_path_and_expected_files(tmp_path):
    missing = tmp_path / "nope"
    with pytest.raises(DataSourceError, match="nope.*train-images-idx3-ubyte"):
        ms.load_mnist(missing)


def test_missing_file_named(tmp_path):
    _write_tiny_mnist(tmp_path)
    (tmp_path / "t10k-labels-idx1-ubyte.gz").unlink()
    with pytest.raises(DataSourceError, match=r"lacks t10k-labels-idx1-ubyte\[\.gz\]"):
        ms.load_mnist(tmp_path)


def test_malformed_files_rejected(tmp_path):
    _write_tiny_mnist(tmp_path)
    bad = tmp_path / "train-images-idx3-ubyte.gz"
    bad.write_bytes(gzip.compress(b"\x00\x00\x0d\x03" + b"\x00" * 20))  # float type code
    with pytest.raises(DataSourceError, match="train-images-idx3-ubyte.gz.*not an unsigned-byte IDX"):
        ms.load_mnist(tmp_path)
    ms.write_idx(bad, np.zeros((100, 28, 28)))
    truncated = tmp_path / "t10k-images-idx3-ubyte.gz"
    truncated.write_bytes(gzip.compress(gzip.decompress(truncated.read_bytes())[:-5]))
    with pytest.raises(DataSourceError, match="t10k-images.*header says shape"):
        ms.load_mnist(tmp_path)
    bad.write_bytes(b"garbage, not gzip")
    with pytest.raises(DataSourceError, match="Cannot read MNIST file"):
        ms.load_mnist(tmp_path)


def test_inconsistent_files_rejected(tmp_path):
    _write_tiny_mnist(tmp_path)
    ms.write_idx(tmp_path / "train-labels-idx1-ubyte.gz", np.zeros(99))
    with pytest.raises(DataSourceError, match="100 images but 99 labels"):
        ms.load_mnist(tmp_path)
    ms.clear_memo()
    ms.write_idx(tmp_path / "train-labels-idx1-ubyte.gz", np.full(100, 12))
    with pytest.raises(DataSourceError, match="labels in 0..9"):
        ms.load_mnist(tmp_path)
    ms.write_idx(tmp_path / "train-labels-idx1-ubyte.gz", np.zeros(100))
    ms.write_idx(tmp_path / "train-images-idx3-ubyte.gz", np.zeros((100, 14, 14)))
    with pytest.raises(DataSourceError, match=r"\(N, 28, 28\)"):
        ms.load_mnist(tmp_path)


def test_bad_split_name():
    with pytest.raises(InvalidEnvArgument, match="'dev'"):
        ms.load_split("dev")
