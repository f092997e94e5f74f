"""The evaluation protocol of each task family: which metrics an episode yields and how.

A :class:`TaskProtocol` turns one executed episode (an :class:`EpisodeTrace`) into per-episode metric
values. The harness averages them. Every metric declares the value a *failed* episode (the agent
raised, or returned a bad plan) scores, its worst value, so failures lower the mean instead of
vanishing from it.
"""
from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium
import numpy as np

from pomdp_plan_bench.errors import InvalidEnvArgument
from pomdp_plan_bench.scoring.protocol import Plan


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
    terminated: bool = False
    truncated: bool = False  # by the env (its horizon)
    plan_exhausted: bool = False  # the plan ended before the env ended the episode (harness truncation)
    plans: list[tuple[int, Plan]] = field(default_factory=list)  # (step the plan started at, plan)


class TaskProtocol:
    """Base class: the metrics of one task family and how to compute them from a trace."""

    name: str = "generic"
    metrics: tuple[MetricDef, ...] = (MetricDef("return", "Return", True, 0.0),)
    primary: str = "return"  # the metric normalized scores and leaderboard figures use
    full_plan: bool = False  # True where a plan must cover the whole horizon (else the episode fails)

    def episode_metrics(self, trace: EpisodeTrace) -> dict[str, float]:
        """The value of every (defined) metric for one episode."""
        return {"return": float(np.sum(trace.rewards))}

    def failed_metrics(self) -> dict[str, float]:
        """The values a failed episode scores: each non-optional metric's worst value."""
        return {m.name: m.worst for m in self.metrics if not m.optional}

    def metric(self, name: str) -> MetricDef:
        for m in self.metrics:
            if m.name == name:
                return m
        raise KeyError(f"{self.name} has no metric {name!r}; it has {[m.name for m in self.metrics]}")


class MazeTask(TaskProtocol):
    """MemoryMaze2D (appendix B.2): Return (1 at the goal, else eq. 12), Distance, Maze MSE, Success.

    Return is the env's reward sum when the env ended the episode (goal: 1; wall hit or horizon:
    eq. 12). When the plan ends first, the harness truncates the episode and scores eq. 12 at the
    final distance itself, r = (2 size - d) / (2 size). As d = 0 at the goal, every episode's
    Return is 1 - Distance / (2 size). Success is 1 where the episode ended on the goal (the env's
    final distance is 0), else 0. Maze MSE compares the plan's predicted "view" observations,
    scaled to [0, 1] by / 255, with the views the env returned at the same steps; it is defined only
    for plans that predict observations.
    """

    name = "maze"
    primary = "return"

    def __init__(self, size: int) -> None:
        self.size = int(size)
        # The farthest a cell can be in L1 is 2 (size - 1) < 2 size; eq. 12 then gives > 0, so the
        # worst distance 2 size matches the worst return 0.
        self.metrics = (
            MetricDef("maze_mse", "Maze MSE", False, 1.0, optional=True),
            MetricDef("distance", "Distance", False, float(2 * self.size)),
            MetricDef("return", "Return", True, 0.0),
            # Return is affine in Distance; the paper's Table 1 "Return" fits a success rate instead.
            MetricDef("success", "Success", True, 0.0),
        )

    def episode_metrics(self, trace: EpisodeTrace) -> dict[str, float]:
        distance = float(_info_distance(trace.final_info))
        if trace.plan_exhausted:
            ret = (2 * self.size - distance) / (2 * self.size)  # eq. 12 (the env did not end it)
        else:
            ret = float(np.sum(trace.rewards))
        # Stepping onto the goal ends the episode, so distance 0 at the end is reaching the goal.
        out = {"distance": distance, "return": float(ret), "success": float(distance == 0.0)}
        mse = _maze_mse(trace)
        if mse is not None:
            out["maze_mse"] = mse
        return out


def _info_distance(info: dict) -> float:
    if "distance" not in info:
        raise KeyError(f"the maze's info has no 'distance' (the final L1 distance to the goal); keys: {sorted(info)}")
    return float(info["distance"])


def _maze_mse(trace: EpisodeTrace) -> float | None:
    """Mean over executed steps of the per-step MSE between predicted and actual [0, 1] views."""
    errors = []
    starts = [start for start, _ in trace.plans] + [len(trace.actions)]
    for (start, plan), end in zip(trace.plans, starts[1:]):
        predicted = plan.observations
        if isinstance(predicted, dict):
            predicted = predicted.get("view")
        if predicted is None:
            continue
        predicted = np.asarray(predicted, dtype=np.float64) / 255.0  # (H, 3, 3, 3)
        # The steps this plan played: start .. end - 1 (a closed-loop re-plan cuts it at `end`).
        for k in range(min(len(predicted), end - start)):
            actual = np.asarray(trace.observations[start + k]["view"], dtype=np.float64) / 255.0
            errors.append(np.mean((predicted[k] - actual) ** 2))
    return float(np.mean(errors)) if errors else None


class SMNISTTask(TaskProtocol):
    """SMNIST (section 5.2): pixel MSE and PSNR (peak 2) of the plan against y = x1 + x2, and pair
    identification accuracy (the plan is strictly nearer to its own y than to 99 distractor pairs'
    superpositions), as the env reports them in its final info (``smnist.metrics``).

    The plan must cover all 784 pixels: a shorter plan fails the episode. PSNR is capped at
    100 dB so that one perfect plan (+inf dB) does not make the mean infinite.
    """

    name = "smnist"
    full_plan = True
    metrics = (
        MetricDef("mse", "MSE", False, 4.0),  # predictions and targets lie in [0, 2]
        MetricDef("psnr", "PSNR", True, 0.0),  # the PSNR (peak 2) of the worst MSE 4
        MetricDef("pair_accuracy", "Pair acc.", True, 0.0),
    )
    # The normalized score uses pair identification: MSE rewards a blurry mean digit (the memoryless
    # agent's constant plan is 88 % of the way from random to oracle in MSE, 1 % in pair accuracy).
    primary = "pair_accuracy"
    PSNR_CAP = 100.0

    def episode_metrics(self, trace: EpisodeTrace) -> dict[str, float]:
        info = trace.final_info
        return {"mse": float(info["plan_mse"]), "psnr": float(min(info["plan_psnr"], self.PSNR_CAP)),
                "pair_accuracy": float(bool(info["pair_identified"]))}


class BCMTask(TaskProtocol):
    """BlindColorMatching (section 5.4): success (all 3 cubes on their tiles) and cubes placed."""

    name = "bcm"
    metrics = (
        MetricDef("success", "Success", True, 0.0),
        MetricDef("placed", "Cubes placed", True, 0.0),
        MetricDef("return", "Return", True, 0.0),
    )
    primary = "success"

    def episode_metrics(self, trace: EpisodeTrace) -> dict[str, float]:
        placed = np.asarray(trace.final_info["placed"])
        n_placed = float(np.sum(placed)) if placed.ndim else float(placed)
        n_cubes = placed.size if placed.ndim else 3
        return {"success": float(n_placed >= n_cubes), "placed": n_placed,
                "return": float(np.sum(trace.rewards))}


# Families by the module of the env's entry point; extra ids (tests, plug-ins) by register_task.
_FAMILIES: dict[str, Callable[[dict], TaskProtocol]] = {
    "pomdp_plan_bench.envs.maze.": lambda kwargs: MazeTask(kwargs.get("size", 9)),
    "pomdp_plan_bench.envs.smnist.": lambda kwargs: SMNISTTask(),
    "pomdp_plan_bench.envs.bcm.": lambda kwargs: BCMTask(),
}
_BY_ID: dict[str, TaskProtocol] = {}


def resolve_spec(env_id: str) -> gymnasium.envs.registration.EnvSpec:
    """gymnasium.spec, also for "module:EnvId" ids (as gymnasium.make accepts them)."""
    if ":" in env_id:
        module, _, env_id = env_id.partition(":")
        importlib.import_module(module)  # registers its envs, as gymnasium.make would
    return gymnasium.spec(env_id)


def register_task(env_id: str, task: TaskProtocol) -> None:
    """Score `env_id` with `task` (for envs outside the suite, e.g. a test's fake env)."""
    _BY_ID[env_id] = task


def task_for(env_id: str) -> TaskProtocol:
    """The evaluation protocol of a registered env id."""
    spec = resolve_spec(env_id)
    if spec.id in _BY_ID:
        return _BY_ID[spec.id]
    entry = spec.entry_point if isinstance(spec.entry_point, str) else getattr(spec.entry_point, "__module__", "")
    for prefix, make in _FAMILIES.items():
        if entry.startswith(prefix):
            return make(dict(spec.kwargs))
    raise InvalidEnvArgument(
        f"{env_id} has no evaluation protocol: its entry point {entry!r} is not one of the suite's task "
        f"families {sorted(_FAMILIES)}; register one with pomdp_plan_bench.scoring.tasks.register_task."
    )
