"""The suite's file primitives: atomic writes, a file's sha256, reading a TOML file into our errors.

Atomic writes: every file another process or a later run reads (a dataset, a card, a result, a
checkpoint, a cache) is written to a temporary file in the destination's folder, flushed to disk
and renamed onto the destination with `os.replace`. A reader sees the old file or the new one,
never half of one, and a failed write leaves neither a damaged destination nor a stray temporary
file. The temporary name is hidden (`.NAME.PID.RANDOM.tmp`) and unique per write, so two writers
(or a writer orphaned by a killed build and its successor) never share one.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import secrets
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pomdp_plan_bench.errors import InvalidArgument, PomdpBenchError


def temporary_sibling(path: Path, keep_suffix: bool = False) -> Path:
    """A fresh hidden name beside `path` for writing it: `.NAME.PID.RANDOM.tmp`; with `keep_suffix`,
    `.STEM.PID.RANDOM.tmp.SUFFIX`, for writers that pick the format from the file name."""
    token = f"{os.getpid()}.{secrets.token_hex(4)}"
    if keep_suffix:
        return path.with_name(f".{path.stem}.{token}.tmp{path.suffix}")
    return path.with_name(f".{path.name}.{token}.tmp")


def _fsync_file(path: Path) -> None:
    with open(path, "rb") as f:
        os.fsync(f.fileno())


def _fsync_folder(folder: Path) -> None:
    """Make a rename in `folder` durable; a no-op where folders cannot be opened (Windows)."""
    if not hasattr(os, "O_DIRECTORY"):
        return
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some filesystems refuse fsync on a folder; the rename itself is still atomic
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], keep_suffix: bool = False) -> Iterator[Path]:
    """A temporary path in `path`'s folder to write the file at; when the block ends without an
    exception the file is fsync'ed and renamed onto `path`, and when it raises the temporary file
    is removed and `path` is left as it was.

    The folder must exist. A `path` that is a folder is refused (InvalidArgument), before anything
    is written. `keep_suffix` keeps `path`'s suffix on the temporary name (for writers such as
    matplotlib's `savefig` that choose the format from it).

        with atomic_path(out) as tmp:
            torch.save(blob, tmp)
    """
    path = Path(path)
    if path.is_dir():
        raise InvalidArgument(f"{path} is a folder; name the file to write, e.g. {path / 'out'}.")
    tmp = temporary_sibling(path, keep_suffix)
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_folder(path.parent)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write `data` to `path` atomically (see `atomic_path`); returns `path`."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """Write `text` to `path` atomically (see `atomic_path`); returns `path`."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding=encoding)
    return path


def file_sha256(path: str | os.PathLike[str]) -> str:
    """sha256 (hex) of a file's bytes, or of a folder's files (relative paths and bytes, in sorted order)."""
    path = Path(path)
    h = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for f in files:
        if path.is_dir():
            h.update(str(f.relative_to(path)).encode() + b"\0")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 22), b""):
                h.update(block)
    return h.hexdigest()


def read_toml(
    path: str | os.PathLike[str], error: type[PomdpBenchError], what: str, missing: str, alternative: str = ""
) -> dict[str, Any]:
    """The table of a TOML file; every way it cannot be read is an `error` naming the file.

    what: the kind of file, for the message ("dataset card"); missing: what to do when it does
    not exist ("see `pomdp-bench datasets list` for the cards"); alternative: a remedy besides
    fixing the file ("remove it from the cards folder").
    """
    path = Path(path)
    other = f" or {alternative}" if alternative else ""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{what} {path} does not exist; {missing}.") from None
    except UnicodeDecodeError as e:
        raise error(f"{what} {path} is not UTF-8 text (byte {e.start}: {e.reason}); save it as UTF-8{other}.") from None
    except OSError as e:
        raise error(f"{what} {path} cannot be read ({e.strerror or e}).") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{what} {path} is not valid TOML: {e}; fix it{other}.") from None
