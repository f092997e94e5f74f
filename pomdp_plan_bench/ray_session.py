"""The Ray session of a command run with `--executor ray` (`pomdp-bench collect` and `pomdp-bench score`).

``with ray_session(cpus, address) as ray:`` joins the caller's session if one is up (a notebook,
the tests), else the cluster at `address`, else starts a local Ray with `cpus` CPUs. A session it
began is shut down when the block ends. A local Ray it started is also gone when this process is
killed (SIGKILL included): Ray ends most of it by itself, and a watchdog process (`ray_reaper`)
kills what Ray would leave running for a minute. A cluster joined with `address` belongs to
whoever started it and is left alone.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

from pomdp_plan_bench import ray_reaper
from pomdp_plan_bench.errors import ExecutorError, PomdpBenchError

RAY_INSTALL = 'pip install ray (in the clone: pip install ".[ray]")'


def import_ray() -> ModuleType:
    """The `ray` module, or ExecutorError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ExecutorError(
            f"--executor ray needs Ray, which does not import here; install it with {RAY_INSTALL}."
        ) from None
    return ray


def check_reachable(address: str) -> None:
    """Fail in seconds on a HOST:PORT no Ray answers at (Ray itself retries for minutes)."""
    host, sep, port = address.rpartition(":")
    if not sep or "://" in address or not port.isdigit():  # "auto", "ray://...": Ray resolves them itself
        return
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as e:
        raise ExecutorError(
            f"no Ray cluster answers at --address {address} ({e.strerror or e}); start one there with "
            "`ray start --head --port PORT`, or pass the address it printed."
        ) from None


class LocalRayReaper:
    """The watchdog of a local Ray this process starts (see `ray_reaper`): `start()` just before
    `ray.init`, `stop()` after `ray.shutdown()`. Should this process die first, the watchdog's
    stdin pipe closes without the word `stop`, and it kills that Ray's processes."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = None

    def start(self) -> None:
        if not sys.platform.startswith("linux"):  # it reads /proc; elsewhere Ray's own clean-up is all there is
            return
        spare = ",".join(map(str, sorted(ray_reaper.children(os.getpid()))))  # this process's own, not Ray's
        # Its own session: a Ctrl-C or hang-up sent to the terminal's process group does not end it first.
        self._proc = subprocess.Popen(
            [sys.executable, "-I", ray_reaper.__file__, str(os.getpid()), spare],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )

    def stop(self, kill: bool = False, timeout_s: float = 30.0) -> None:
        """Let the watchdog go, after `ray.shutdown()`; with `kill`, have it kill the local Ray's
        processes first (what a failed `ray.init` left). Waits for it to exit."""
        if self._proc is None:
            return
        proc, self._proc = self._proc, None
        assert proc.stdin is not None  # started with stdin=PIPE
        try:
            if not kill:
                proc.stdin.write(b"stop\n")
            proc.stdin.close()
            proc.wait(timeout_s)
        except (OSError, subprocess.TimeoutExpired):
            proc.kill()
            proc.wait()


def _connect(ray: ModuleType, cpus: int, address: str | None) -> tuple[bool, LocalRayReaper | None]:
    """Join the Ray session: the caller's if one is up, else `address`, else a new local one.

    Whether this call began the session (and so must shut it down), and for a local Ray the
    watchdog that kills it should this process die."""
    if ray.is_initialized():  # the caller's session is used as it is
        return False, None
    if address:
        check_reachable(address)
    reaper = None if address else LocalRayReaper()
    try:
        if address:  # an existing cluster decides its own resources
            ray.init(address=address, log_to_driver=False)
        else:
            assert reaper is not None
            reaper.start()
            ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False)
    except BaseException as e:
        if reaper is not None:
            reaper.stop(kill=True)  # whatever a failed or interrupted start left running
        if not isinstance(e, Exception):  # Ctrl-C
            raise
        # Ray raises ConnectionError, RuntimeError, ValueError...: one line
        where = f"the Ray cluster at {address!r}" if address else "a local Ray instance"
        raise ExecutorError(f"cannot start or join {where}: {type(e).__name__}: {e}") from None
    return True, reaper


@contextmanager
def ray_session(cpus: int, address: str | None) -> Iterator[ModuleType]:
    """The `ray` module, joined to a session for the block (see the module docstring)."""
    ray = import_ray()
    began, reaper = _connect(ray, cpus, address)
    try:
        yield ray
    finally:
        if began:
            try:
                ray.shutdown()
            finally:
                if reaper is not None:
                    reaper.stop()


def cancel(ray: ModuleType, refs: list) -> None:
    """Cancel the tasks of `refs` that still run: on a shared cluster they would run on for nothing."""
    for ref in refs:
        try:
            ray.cancel(ref, force=True)
        except Exception:  # noqa: BLE001 — finished or already gone
            pass


@contextmanager
def task_errors(ray: ModuleType, what: str, again: str) -> Iterator[None]:
    """Raise a failed Ray task's error as it would be raised locally, and a lost task as one line.

    what: the tasks, for the message ("scoring episodes"); again: how to go on after a lost task."""
    try:
        yield
    except ray.exceptions.RayTaskError as e:
        cause = getattr(e, "cause", None)
        if isinstance(cause, PomdpBenchError):  # bad input found in the worker: one line, as locally
            raise cause from None
        if isinstance(cause, Exception):  # an error of the env or the code: raised as it would be locally
            raise cause from e
        raise ExecutorError(f"a Ray task {what} failed: {_first_line(e)}") from None
    except ray.exceptions.RayError as e:  # the worker or its node died, the task was cancelled...
        raise ExecutorError(f"a Ray task {what} was lost ({type(e).__name__}: {_first_line(e)}); {again}") from None


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
