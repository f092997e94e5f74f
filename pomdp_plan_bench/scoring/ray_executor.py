"""Scoring on Ray (`pomdp-bench score --executor ray`): each chunk of episodes is one Ray task.

A task scores its chunk exactly as a local worker process does (its own env and its own agent
process, with the same limits), and returns the same episode records; the harness sorts them by
episode index, so the numbers equal `--workers 1`. An agent that crashes or hangs fails its episode
inside the task; only a task that itself fails (its worker died, the env could not be made) fails
the run.

A local Ray that the run starts (no `--address`, no session of the caller's) is gone when the run
is: `ray.shutdown()` when it ends, and when the scoring process is killed (SIGKILL included) a
watchdog process (`ray_reaper`) kills what Ray itself would leave running for a minute.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

from pomdp_plan_bench.errors import ExecutorError, PomdpBenchError
from pomdp_plan_bench.scoring import ray_reaper

EXECUTORS: tuple[str, ...] = ("process", "ray")
RAY_INSTALL = 'pip install "pomdp-plan-bench[ray]" (in a checkout: pip install -e ".[ray]")'


def import_ray() -> ModuleType:
    """The `ray` module, or ExecutorError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ExecutorError(
            f"--executor ray needs Ray, which does not import here; install it with {RAY_INSTALL}."
        ) from None
    return ray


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


def _connect(ray: ModuleType, workers: int, address: str | None) -> tuple[bool, LocalRayReaper | None]:
    """Join the Ray session: the caller's if one is up, else `address`, else a new local one.

    Whether this call began the session (and so must shut it down), and for a local Ray the
    watchdog that kills it should this process die."""
    if ray.is_initialized():  # the caller's session (a notebook, the tests) is used as it is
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
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    except BaseException as e:
        if reaper is not None:
            reaper.stop(kill=True)  # whatever a failed or interrupted start left running
        if not isinstance(e, Exception):  # Ctrl-C
            raise
        # Ray raises ConnectionError, RuntimeError, ValueError...: one line
        where = f"the Ray cluster at {address!r}" if address else "a local Ray instance"
        raise ExecutorError(f"cannot start or join {where}: {type(e).__name__}: {e}") from None
    return True, reaper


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


def _task(fn: Callable[[Any, list], list], job: Any, items: list, paths: Sequence[str]) -> list:
    """Run `fn(job, items)` in a Ray worker that also finds the modules the harness found."""
    # Agent and plug-in modules are imported from where the harness imported them (as the local agent
    # process gets the harness's sys.path); entries missing on this machine are skipped.
    added = [p for p in paths if p not in sys.path and os.path.isdir(p)]
    sys.path.extend(added)
    try:
        return fn(job, items)
    finally:
        for p in added:
            if p in sys.path:
                sys.path.remove(p)


def run_on_ray(fn: Callable[[Any, list], list], job: Any, chunks: list[list], address: str | None) -> list[list]:
    """`fn(job, chunk)` for every chunk, one Ray task each; the results in chunk order."""
    ray = import_ray()
    began, reaper = _connect(ray, len(chunks), address)
    refs: list = []
    try:
        # One CPU per task: the env steps in the task, the agent process mostly waits on it or plans.
        remote = ray.remote(num_cpus=1)(_task)
        paths = [p for p in sys.path if p]
        refs = [remote.remote(fn, job, chunk, paths) for chunk in chunks]
        try:
            return ray.get(refs)
        except ray.exceptions.RayTaskError as e:
            cause = getattr(e, "cause", None)
            if isinstance(cause, PomdpBenchError):  # bad input found in the worker: one line, as locally
                raise cause from None
            if isinstance(cause, Exception):  # an error of the env or the harness: raised as it would be locally
                raise cause from e
            raise ExecutorError(f"a Ray task scoring episodes failed: {_first_line(e)}") from None
        except ray.exceptions.RayError as e:  # the worker or its node died, the task was cancelled...
            raise ExecutorError(
                f"a Ray task scoring episodes was lost ({type(e).__name__}: {_first_line(e)}); run the command again."
            ) from None
    except BaseException:
        for ref in refs:  # on a shared cluster the other chunks would run on for nothing
            try:
                ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001 — finished or already gone
                pass
        raise
    finally:
        if began:
            try:
                ray.shutdown()
            finally:
                if reaper is not None:
                    reaper.stop()


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
