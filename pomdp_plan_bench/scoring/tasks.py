"""The task registry: which task spec scores each env id (the types, `Task`, `MetricDef` and
`EpisodeTrace`, are `pomdp_plan_bench.task`'s, re-exported here).

A task spec is one object per env family that says how its episodes are scored. A :class:`Task` is
declared once beside its env family (``pomdp_plan_bench/envs/maze/task.py``, ...)
and attached to each env id at registration (:func:`pomdp_plan_bench.registration.register`); the
harness, the reference agents and the leaderboard look it up with :func:`task_for`, never by module
name or attribute probing. A third-party package adds a task with one ``register`` call.

It declares the plan horizon, the metrics and the primary one, how the final ``info`` of an episode
becomes metric values (the env reports, the harness averages), the privileged oracle hook, the
family's context-oracle and memoryless planners, how many distinct test episodes the public split
holds and how secret test episodes are drawn. Every metric declares the value a *failed* episode
scores, its worst value, so failures lower the mean instead of vanishing from it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import cast

import gymnasium

from pomdp_plan_bench.errors import InvalidEnvArgument
from pomdp_plan_bench.task import EpisodeTrace, MetricDef, Task

__all__ = ["EpisodeTrace", "MetricDef", "Task", "TaskSource", "register_task", "resolve_spec", "task_for"]


TaskSource = Task | Callable[[dict], Task] | str
_TASKS: dict[str, TaskSource] = {}


def resolve_spec(env_id: str) -> gymnasium.envs.registration.EnvSpec:
    """gymnasium.spec, also for "module:EnvId" ids (as gymnasium.make accepts them); an unknown id is
    an InvalidEnvArgument naming it."""
    name = env_id
    if ":" in env_id:
        module, _, name = env_id.partition(":")
        try:
            importlib.import_module(module)  # registers its envs, as gymnasium.make would
        except ImportError as e:
            raise InvalidEnvArgument(f"env id {env_id!r}: module {module!r} does not import ({e}).") from e
    try:
        return gymnasium.spec(name)
    except gymnasium.error.Error as e:
        raise InvalidEnvArgument(
            f"env id {env_id!r} is not registered ({e}); `pomdp-bench list` prints the "
            f"suite's ids, and a plug-in's are 'module:EnvId'."
        ) from e


def register_task(env_id: str, task: TaskSource) -> None:
    """Attach a task spec to a registered env id: a Task, a function(env kwargs) -> Task, or a
    "module:attr" string naming either (imported on first use)."""
    _TASKS[env_id] = task


def task_for(env_id: str) -> Task:
    """The task spec of a registered env id (looked up through its registration)."""
    spec = resolve_spec(env_id)
    source = _TASKS.get(spec.id)
    if source is None:
        raise InvalidEnvArgument(
            f"{env_id} has no task spec, so it cannot be scored; register it with "
            f"pomdp_plan_bench.registration.register(id, entry_point, task=...) (or attach one to an existing id "
            f"with pomdp_plan_bench.scoring.tasks.register_task)."
        )
    if isinstance(source, str):
        module, _, attr = source.partition(":")
        source = getattr(importlib.import_module(module), attr)
    if isinstance(source, Task):
        return source
    if isinstance(source, type) and issubclass(source, Task):
        return source()
    task = cast("Callable[[dict], object]", source)(dict(spec.kwargs))
    if not isinstance(task, Task):
        raise InvalidEnvArgument(f"{env_id}: its task source returned a {type(task).__name__}, not a Task.")
    return task
