"""One build at a time per dataset id: an `fcntl.flock` on `<namespace>/.<name>-vN.lock`, and publishing by rename.

The lock is held for the whole of a build (shards, merge, publish, card update). The kernel drops
it when its holder dies, however it dies, so a lock file left behind never blocks a later build.
Pool workers forked by a build close their copy of the lock (`close_inherited_locks`), so the lock
lives exactly as long as the build's own process.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pomdp_plan_bench.errors import DatasetBusyError

_HELD: set[int] = set()  # fds of the locks this process holds (closed in forked workers)


def lock_path(dataset_dir: Path) -> Path:
    """The lock file of the dataset at `dataset_dir` (hidden, beside it, so Minari never lists it)."""
    return dataset_dir.parent / f".{dataset_dir.name}.lock"


@contextmanager
def dataset_lock(dataset_dir: Path, dataset_id: str, wait: bool = False) -> Iterator[None]:
    """Hold the exclusive build lock of `dataset_id`; wait for it, or raise DatasetBusyError at once."""
    path = lock_path(dataset_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise DatasetBusyError(
                f"dataset {dataset_id} is being built by another process (pid {holder}, lock {path}); wait for it "
                f"to finish, then check it with `pomdp-bench datasets verify`."
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        _HELD.add(fd)
        try:
            yield
        finally:
            _HELD.discard(fd)
    finally:
        os.close(fd)  # closing the last descriptor releases the lock


def is_locked(dataset_dir: Path) -> bool:
    """True while some process holds the build lock of the dataset at `dataset_dir`."""
    path = lock_path(dataset_dir)
    if not path.exists():
        return False
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def close_inherited_locks() -> None:
    """In a forked child: close the inherited lock descriptors (the parent keeps its locks)."""
    for fd in list(_HELD):
        try:
            os.close(fd)
        except OSError:
            pass
    _HELD.clear()


_RENAME_EXCHANGE = 2


def _renameat2_exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one atomic step (Linux renameat2); False where the system cannot."""
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    fn = getattr(libc, "renameat2", None)
    if fn is None:
        return False
    at_fdcwd = -100
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EPERM, errno.ENOTSUP):
        return False  # a filesystem or kernel without RENAME_EXCHANGE
    raise OSError(err, os.strerror(err), str(a))


def publish(new: Path, target: Path) -> Path | None:
    """Move the folder `new` to `target`; an existing target is swapped out atomically where possible.

    Returns where the old dataset now is (to delete), or None if there was none.
    """
    if not target.exists():
        os.replace(new, target)
        return None
    if _renameat2_exchange(new, target):
        return new  # `new` now holds the old dataset
    # Two renames: a reader may see no dataset for an instant, never a mixed one.
    old = target.parent / f".{target.name}.old-{os.getpid()}-{time.monotonic_ns()}"
    os.replace(target, old)
    os.replace(new, target)
    return old
