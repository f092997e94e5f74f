"""The task spec's types: `Task`, the base class each env family subclasses beside its env
(`envs/maze/task.py`, ...), the `MetricDef`s it declares, and the `EpisodeTrace` its metrics are
computed from.

They sit beside `contract.py`, below the envs, so that an env family's task spec imports nothing
of scoring; the registry that attaches a task to an env id (`register_task`, `task_for`) is the
scoring package's (`pomdp_plan_bench.scoring.tasks`, which re-exports these types).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium
import numpy as np

from pomdp_plan_bench.contract import Plan
from pomdp_plan_bench.errors import InvalidEnvArgument


@dataclass(frozen=True)
class MetricDef:
    """One reported metric."""

    name: str  # e.g. "return"
    label: str  # the column header, e.g. "Return"
    higher_is_better: bool
    worst: float  # the value a failed episode scores
    optional: bool = False  # reported only for episodes where it is defined (Maze MSE)


@dataclass
class EpisodeTrace:
    """What happened in one scored episode, as the harness saw it (never shown to the agent)."""

    env_id: str
    env_kwargs: dict
    seed: int
    observations: list  # obs at which each action was taken: observations[0] is reset's, then one per step
    actions: list  # the actions executed
    rewards: list[float]
    reset_info: dict  # reset's info without the context
    final_info: dict  # the last step's info (reset_info if no step was taken)
    final_observation: Any  # the observation after the last executed action
    horizon: int = 0  # the task's plan horizon H
    terminated: bool = False
    truncated: bool = False  # by the env (its horizon)
    plan_exhausted: bool = False  # the plan ended before the env ended the episode (harness truncation)
    plans: list[tuple[int, Plan]] = field(default_factory=list)  # (step the plan started at, plan)


class Task:
    """Base class of a task spec; a family overrides what differs (see the module docstring)."""

    name: str = "generic"  # the family, e.g. "maze"
    title: str = ""  # the leaderboard's section title (default: the name)
    metrics: tuple[MetricDef, ...] = (MetricDef("return", "Return", True, 0.0),)
    primary: str = "return"  # the metric normalized scores and leaderboard figures use
    full_plan: bool = False  # True where a plan must cover the whole horizon (else the episode fails)
    # Reference planners of the family, "module:factory" (factory(task, checkpoint, seed) -> Agent).
    context_oracle: str | None = None
    memoryless: str | None = None
    walker: str | None = None
    # The oracle hook, "module:function": function(twin_env, obs, info, context, horizon, seed) -> Plan,
    # run inside the harness on a twin of the episode just reset with the episode's seed.
    oracle: str = "pomdp_plan_bench.agents.oracle:expert_rollout"

    def plan_horizon(self, env: gymnasium.Env) -> int:
        """The number of plan steps H the env allows before it truncates (default: max_episode_steps)."""
        steps = env.spec.max_episode_steps if env.spec is not None else None
        if steps is None:
            raise InvalidEnvArgument(
                f"task {self.name!r}: {env.spec.id if env.spec else env} declares no plan "
                f"horizon; override Task.plan_horizon or register it with max_episode_steps."
            )
        return int(steps)

    def episode_metrics(self, trace: EpisodeTrace) -> dict[str, float]:
        """The value of every (defined) metric for one episode."""
        return {"return": float(np.sum(trace.rewards))}

    def failed_metrics(self) -> dict[str, float]:
        """The values a failed episode scores: each non-optional metric's worst value."""
        return {m.name: m.worst for m in self.metrics if not m.optional}

    def metric(self, name: str) -> MetricDef:
        """The definition of metric `name`."""
        for m in self.metrics:
            if m.name == name:
                return m
        raise KeyError(f"{self.name} has no metric {name!r}; it has {[m.name for m in self.metrics]}")

    def public_test_episodes(self, env_kwargs: dict) -> int | None:
        """How many distinct episodes the public test split holds (None: as many as seeds)."""
        return None

    def secret_env_kwargs(self, env_kwargs: dict) -> dict:
        """The scoring kwargs of a secret-seed run (default: the same test split, other seeds)."""
        return dict(env_kwargs)

    def held_out(self, env: gymnasium.Env, seed: int) -> bool:
        """Whether a secret episode `seed` is disjoint from train and validation (default: the test
        split already is)."""
        return True

    def reference(self, role: str) -> str | None:
        """The family's "module:factory" of a reference planner role, or None."""
        return {"context-oracle": self.context_oracle, "memoryless": self.memoryless, "walker": self.walker}.get(role)
