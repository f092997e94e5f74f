"""Minari 0.5's on-disk layout, written directly with h5py (chunked, compressed, deterministic).

A dataset `ns/name-v0` lives at `$MINARI_DATASETS_PATH/ns/name-v0/data/` with two files:

* `main_data.hdf5`: one group `episode_{i}` per episode (attrs `id`, `seed`, `total_steps`) holding
  `observations` (T+1 rows; a group of datasets for a Dict space), `actions`, `rewards`,
  `terminations`, `truncations` (T rows) and `infos/state/<key>` (T+1 rows), as Minari's own
  HDF5 writer lays them out, so `minari.load_dataset` and `minari show` read it unchanged.
* `metadata.json`: Minari's metadata keys plus ours under `pomdp_plan_bench`.

Why not Minari's writer: it stores every array unchunked-uncompressed in effect (chunks=True,
no filter), about 4-30x larger than needed here; h5py filters (gzip/lzf) are read transparently
by Minari's reader. Determinism: no timestamps (track_times=False), fixed creation order
(track_order=True, as Minari), a pinned file-format version (libver), fixed chunk shapes, and
episodes are copied from the shard files into the main file in episode order, so the bytes do
not depend on how many workers built the shards.

Checksums (`pomdp_plan_bench.checksum` in metadata.json, `scheme` 2): `sha256` is the sha256 of the
bytes of `main_data.hdf5` (the number a card's `[canonical]` table records). `metadata_sha256` is the
sha256 of metadata.json's own bytes with that field's value written as 64 zeros, so every byte of
the metadata (the normalization statistics included) is covered too. It is not in the cards: it
also hashes the Minari version and the serialized spaces, which vary with the installed libraries.
A checksum record of any other form (no `scheme` 2 with its `metadata_sha256`) is refused as damaged.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import h5py
import numpy as np

from pomdp_plan_bench.data.episodes import Episode
from pomdp_plan_bench.errors import DataSourceError
from pomdp_plan_bench.fileio import atomic_write_bytes

MAIN_FILE = "main_data.hdf5"
METADATA_FILE = "metadata.json"
LIBVER = ("v110", "v110")  # pinned so a newer HDF5 library writes the same object-header format
CHUNK_ROWS = 8192  # rows per chunk along time; fixed so the layout never depends on the machine


def open_h5(path: Path, mode: str) -> h5py.File:
    """Open an HDF5 file with the settings every file of a dataset uses."""
    if mode == "r":
        return h5py.File(path, "r")
    return h5py.File(path, mode, libver=LIBVER, track_order=True, track_times=False)


def _filters(compression: str, dtype: np.dtype) -> dict:
    if compression == "none":
        return {}
    opts: dict[str, Any] = {"compression": compression}
    if compression == "gzip":
        opts["compression_opts"] = 6  # zlib's default, fixed: the bytes, and so the cards' checksums, depend on it
    if dtype.itemsize > 1:
        opts["shuffle"] = True  # byte-shuffle: the high bytes of small ints/floats compress away
    return opts


def _write_array(group: h5py.Group, key: str, data: np.ndarray, compression: str) -> None:
    data = np.ascontiguousarray(data)
    rows = max(1, min(len(data), CHUNK_ROWS))
    group.create_dataset(
        key,
        data=data,
        chunks=(rows, *data.shape[1:]),
        maxshape=(None, *data.shape[1:]),
        track_times=False,
        **_filters(compression, data.dtype),
    )


def _write_tree(group: h5py.Group, key: str, data: Any, compression: str) -> None:
    if isinstance(data, dict):
        sub = group.create_group(key, track_order=True)
        for k in sorted(data):  # Minari reads Dict keys by name; sorted keeps the bytes fixed
            _write_tree(sub, k, data[k], compression)
    else:
        _write_array(group, key, np.asarray(data), compression)


def write_episode(file: h5py.File, episode_id: int, episode: Episode, compression: str) -> None:
    """Write one episode group, in Minari's layout."""
    group = file.create_group(f"episode_{episode_id}", track_order=True)
    group.attrs["id"] = np.int64(episode_id)
    group.attrs["seed"] = np.int64(episode.seed)
    group.attrs["total_steps"] = np.int64(episode.num_steps)
    _write_tree(group, "observations", episode.observations, compression)
    _write_tree(group, "actions", episode.actions, compression)
    _write_array(group, "rewards", episode.rewards, compression)
    _write_array(group, "terminations", episode.terminations, compression)
    _write_array(group, "truncations", episode.truncations, compression)
    if episode.state:
        _write_tree(group, "infos", {"state": episode.state}, compression)


def merge_shards(shard_files: list[Path], out: Path) -> int:
    """Copy every episode group of the shards (in order) into `out`; return the number of episodes.

    h5py's copy (H5Ocopy) moves the compressed chunks as they are, without re-compressing.
    """
    n = 0
    with open_h5(out, "w") as dst:
        for path in shard_files:
            with open_h5(path, "r") as src:
                for name in sorted(src, key=lambda s: int(s.split("_")[1])):
                    expected = f"episode_{n}"
                    if name != expected:
                        raise ValueError(
                            f"shard {path} holds {name} where {expected} was expected; delete the build folder and collect again."
                        )
                    src.copy(src[name], dst, name=name)
                    n += 1
    return n


_ZEROS = "0" * 64
CHECKSUM_SCHEME = 2  # main_data.hdf5 by sha256, metadata.json by metadata_sha256


def _metadata_field(digest: str) -> bytes:
    # Unescaped quotes around the key: inside a JSON string they would be escaped, so this text is only the field.
    return f'"metadata_sha256": "{digest}"'.encode()


def write_metadata(data_dir: Path, metadata: dict) -> None:
    """Write metadata.json with its own checksum (`metadata_sha256`); temporary name, then rename."""
    metadata["pomdp_plan_bench"]["checksum"].update(scheme=CHECKSUM_SCHEME, metadata_sha256=_ZEROS)
    raw = json.dumps(metadata, sort_keys=False).encode()
    raw = raw.replace(_metadata_field(_ZEROS), _metadata_field(hashlib.sha256(raw).hexdigest()), 1)
    atomic_write_bytes(data_dir / METADATA_FILE, raw)


def metadata_checksum_problem(data_dir: Path) -> str | None:
    """None if metadata.json matches its own `metadata_sha256`, else what is wrong."""
    path = Path(data_dir) / METADATA_FILE
    raw = _read_bytes(path)
    meta = _parse_metadata(raw, path)
    checksum = (
        meta.get("pomdp_plan_bench", {}).get("checksum", {}) if isinstance(meta.get("pomdp_plan_bench"), dict) else {}
    )
    if not isinstance(checksum, dict):
        return "pomdp_plan_bench.checksum is not a table"
    if checksum.get("scheme") != CHECKSUM_SCHEME or "metadata_sha256" not in checksum:
        return (
            f"the checksum record {sorted(checksum)} is not the one `pomdp-bench collect` writes "
            f"(scheme {CHECKSUM_SCHEME}, with metadata_sha256)"
        )
    digest = checksum["metadata_sha256"]
    if not isinstance(digest, str) or len(digest) != 64 or raw.count(_metadata_field(digest)) != 1:
        return f"metadata_sha256={digest!r} is not a 64-digit hex checksum written by the build"
    actual = hashlib.sha256(raw.replace(_metadata_field(digest), _metadata_field(_ZEROS))).hexdigest()
    return None if actual == digest else f"sha256 of metadata.json is {actual}, recorded {digest}"


def _parse_metadata(raw: bytes, path: Path) -> dict:
    try:
        meta = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise DataSourceError(
            f"{path} is not valid JSON ({e}); the dataset is damaged: rebuild it with "
            "`pomdp-bench collect NAME --overwrite`."
        ) from None
    if not isinstance(meta, dict):
        raise DataSourceError(
            f"{path} holds a {type(meta).__name__}, not a JSON object; the dataset is damaged: "
            "rebuild it with `pomdp-bench collect NAME --overwrite`."
        )
    return meta


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as e:
        raise DataSourceError(
            f"cannot read {path} ({e.strerror or e}); the dataset is incomplete or damaged: "
            "rebuild it with `pomdp-bench collect NAME --overwrite`."
        ) from None


def read_metadata(data_dir: Path) -> dict:
    """metadata.json as a dict; DataSourceError (naming the file) if it is missing or not a JSON object."""
    path = Path(data_dir) / METADATA_FILE
    return _parse_metadata(_read_bytes(path), path)


def space_json(space: gym.Space) -> str:
    from minari.serialization import serialize_space

    return serialize_space(space)
