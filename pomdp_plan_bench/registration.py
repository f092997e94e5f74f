"""Every env id of the suite, registered with gymnasium on `import pomdp_plan_bench`.

Entry points are strings, so registering imports none of the env modules (pybullet, MNIST loading)
until an env is made. Truncation is the env's own business (it differs between `mode="plan"` and
`mode="explore"`); each id's `max_episode_steps` is the longest episode its defaults allow (the
explore-mode length, plus one where that last step can terminate the episode; the plan-mode
episode is shorter), for tools that read the spec (d3rlpy, SB3 wrappers): the TimeLimit never ends
an episode before the env does. A `max_episode_steps` passed to `gymnasium.make` that would cut a plan-mode episode raises
`InvalidEnvArgument` at `reset` (`pomdp_plan_bench.envs.limits`).

Each id carries its task spec (``pomdp_plan_bench.scoring.tasks.Task``, declared beside the env
family), which is how scoring finds it. A third-party package registers its own task the same way::

    pomdp_plan_bench.registration.register("MyTask-v0", "my_pkg.env:MyEnv", task=MyTask())
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium

_MAZE = "pomdp_plan_bench.envs.maze.env:MemoryMaze2DEnv"
_MAZE_VEC = "pomdp_plan_bench.envs.maze.vector_env:MemoryMaze2DVectorEnv"
_SMNIST = "pomdp_plan_bench.envs.smnist.env:SMNISTEnv"
_BCM = "pomdp_plan_bench.envs.bcm.env:BlindColorMatchingEnv"
_MAZE_TASK = "pomdp_plan_bench.envs.maze.task:make_task"
_SMNIST_TASK = "pomdp_plan_bench.envs.smnist.task:TASK"
_BCM_TASK = "pomdp_plan_bench.envs.bcm.task:TASK"


@dataclass(frozen=True)
class EnvEntry:
    """One registered configuration."""

    id: str
    entry_point: str
    kwargs: dict = field(default_factory=dict)
    vector_entry_point: str | None = None
    summary: str = ""
    task: str = ""  # "module:attr" of its task spec (a Task, or a function(kwargs) -> Task)
    # The explore-mode episode length of the defaults; one more where the env may terminate on that
    # last step (SMNIST always does, the arm can), so the TimeLimit never also marks it truncated.
    max_episode_steps: int | None = None


ENTRIES: tuple[EnvEntry, ...] = (
    EnvEntry(
        "MemoryMaze2D-9x9-v2",
        _MAZE,
        {"size": 9},
        _MAZE_VEC,
        "9x9 procedural maze, 3x3 RGB view, 100-step burn-in, goal L1 > 8 among the burn-in's cells",
        _MAZE_TASK,
        max_episode_steps=5000,
    ),
    EnvEntry(
        "MemoryMaze2D-15x15-v1",
        _MAZE,
        {"size": 15},
        _MAZE_VEC,
        "15x15 procedural maze, 3x3 RGB view, 300-step burn-in, goal L1 > 12 among the burn-in's cells",
        _MAZE_TASK,
        max_episode_steps=10000,
    ),
    EnvEntry(
        "MemoryMaze2D-9x9-LongHorizon-v2",
        _MAZE,
        {"size": 9, "goal_threshold": 5, "horizon": 256},
        _MAZE_VEC,
        "9x9 maze with a long planning horizon, goal L1 > 5 among the burn-in's cells",
        _MAZE_TASK,
        max_episode_steps=5000,
    ),
    EnvEntry(
        "SMNIST-v0",
        _SMNIST,
        {"resolution": 28},
        None,
        "superimposed MNIST, 28x28 inputs, 1,568-step context, 784-step plan",
        _SMNIST_TASK,
        max_episode_steps=2353,
    ),
    EnvEntry(
        "SMNIST-3.5k-v0",
        _SMNIST,
        {"resolution": 42},
        None,
        "superimposed MNIST, inputs upscaled to 42x42, 3,528-step context, 784-step plan",
        _SMNIST_TASK,
        max_episode_steps=4313,
    ),
    EnvEntry(
        "SMNIST-6.2k-v0",
        _SMNIST,
        {"resolution": 56},
        None,
        "superimposed MNIST, inputs upscaled to 56x56, 6,272-step context, 784-step plan",
        _SMNIST_TASK,
        max_episode_steps=7057,
    ),
    EnvEntry(
        "SMNIST-3.5k-Subset-v0",
        _SMNIST,
        {"resolution": 42, "pixel_subset": True},
        None,
        "SMNIST-3.5k with 784 seeded pixels of each 42x42 digit (the paper's RNN input, B.1): 1,568-step context",
        _SMNIST_TASK,
        max_episode_steps=2353,
    ),
    EnvEntry(
        "SMNIST-6.2k-Subset-v0",
        _SMNIST,
        {"resolution": 56, "pixel_subset": True},
        None,
        "SMNIST-6.2k with 784 seeded pixels of each 56x56 digit (the paper's RNN input, B.1): 1,568-step context",
        _SMNIST_TASK,
        max_episode_steps=2353,
    ),
    EnvEntry(
        "BlindColorMatching-v0",
        _BCM,
        {},
        None,
        "PyBullet KUKA iiwa, 3 cubes onto 3 tiles by color, 22-dim blind observation",
        _BCM_TASK,
        max_episode_steps=3001,
    ),
    EnvEntry(
        "BlindColorMatching-MDP-v0",
        _BCM,
        {"observation": "mdp"},
        None,
        "BlindColorMatching with the full 43-dim state (oracle and debugging use)",
        _BCM_TASK,
        max_episode_steps=3001,
    ),
)


def register(id: str, entry_point: Any, task: Any, **kwargs: Any) -> None:
    """Register env `id` with gymnasium (``gymnasium.register(id, entry_point, **kwargs)``) and attach
    its task spec (a Task, a function(env kwargs) -> Task, or a "module:attr" naming one), so that
    `pomdp-bench score` and `leaderboard` work on it. Safe to call again for the same id."""
    from pomdp_plan_bench.scoring.tasks import register_task

    if id not in gymnasium.registry:
        gymnasium.register(id=id, entry_point=entry_point, **kwargs)
    register_task(id, task)


def register_envs() -> None:
    """Register every id of the suite; safe to call more than once."""
    for entry in ENTRIES:
        register(
            entry.id,
            entry.entry_point,
            entry.task,
            vector_entry_point=entry.vector_entry_point,
            kwargs=dict(entry.kwargs),
            max_episode_steps=entry.max_episode_steps,
        )
