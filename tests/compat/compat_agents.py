"""Agent factories the compat tests score through `--agent compat_agents:...` (module on sys.path)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pomdp_plan_bench.agents.recurrent_policy import RecurrentPolicyAgent, SB3Policy
from pomdp_plan_bench.envs.maze.env import format_observation
from pomdp_plan_bench.scoring.protocol import TaskSpec

# The neighbour cells of a 3x3 view, in action order: up, down, left, right.
NEIGHBOURS = ((0, 1), (2, 1), (1, 0), (1, 2))


class FloorFollower:
    """A memoryless closed-loop maze policy: the first floor (black) neighbour; counts its calls."""

    def act(self, observation: Any, state: Any) -> tuple[int, Any]:
        view = np.asarray(observation["view"])
        floor = [a for a, (r, c) in enumerate(NEIGHBOURS) if not view[r, c].any()]
        return (floor[0] if floor else 0), (0 if state is None else state) + 1


def floor_follower(task: TaskSpec, checkpoint: Path | None, seed: int) -> RecurrentPolicyAgent:
    return RecurrentPolicyAgent(FloorFollower())


def bad_declaration(task: TaskSpec, checkpoint: Path | None, seed: int) -> RecurrentPolicyAgent:
    agent = RecurrentPolicyAgent(FloorFollower())
    agent.replan_every = 0
    return agent


def recurrent_ppo(task: TaskSpec, checkpoint: Path | None, seed: int) -> RecurrentPolicyAgent:
    """A RecurrentPPO maze checkpoint trained with obs_format="flat_float"."""
    from sb3_contrib import RecurrentPPO

    model = RecurrentPPO.load(checkpoint, device="cpu")
    return RecurrentPolicyAgent(SB3Policy(model), preprocess=lambda o: format_observation(o, "flat_float"))
