"""Scoring on Ray (`pomdp-bench score --executor ray`): each chunk of episodes is one Ray task.

A task scores its chunk exactly as a local worker process does (its own env and its own agent
process, with the same limits), and returns the same episode records; the harness sorts them by
episode index, so the numbers equal `--workers 1`. An agent that crashes or hangs fails its episode
inside the task; only a task that itself fails (its worker died, the env could not be made) fails
the run.

The session (the caller's, the cluster at `--address`, or a local Ray that is gone when the run
is, even when the scoring process is killed) is `pomdp_plan_bench.ray_session`'s.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

from pomdp_plan_bench.ray_session import cancel, ray_session, task_errors

EXECUTORS: tuple[str, ...] = ("process", "ray")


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
    with ray_session(len(chunks), address) as ray:
        refs: list = []
        try:
            # One CPU per task: the env steps in the task, the agent process mostly waits on it or plans.
            remote = ray.remote(num_cpus=1)(_task)
            paths = [p for p in sys.path if p]
            refs = [remote.remote(fn, job, chunk, paths) for chunk in chunks]
            with task_errors(ray, "scoring episodes", "run the command again."):
                return ray.get(refs)
        except BaseException:
            cancel(ray, refs)
            raise
