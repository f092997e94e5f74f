"""The SMNIST reference of the carry rows: the second digit exactly, the first as the mean digit.

Under `time_mask_last` (results page, SMNIST) each plan step sees only the second digit's pixel, so
a memory that carries nothing of the first digit across its 784 steps can do no better under MSE
than this plan, and one that carries all of it reaches the context-oracle. It is scored paired with
the carry rows, on the same episodes:

    pomdp-bench score SMNIST-v0 --agent pomdp_plan_bench.agents.second_digit:smnist \\
        --episodes 500 --seed 0 --label "second digit only (first as its mean)" --out smnist-second-digit-500.json
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pomdp_plan_bench.agents.random_agent import _no_checkpoint
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.scoring.protocol import Plan, TaskSpec


class SecondDigitOnly:
    """Plans x2 + mean digit: what the context shows last, plus the best constant guess of the first."""

    def __init__(self, task: TaskSpec) -> None:
        from pomdp_plan_bench.envs.smnist.metrics import mean_superposition
        from pomdp_plan_bench.envs.smnist.mnist_source import load_split

        if task.env_kwargs.get("resolution", 28) != 28 or task.env_kwargs.get("pixel_subset", False):
            raise AgentError("agent 'second-digit': only the 28x28 full-pixel SMNIST (SMNIST-v0) is supported.")
        self.mean_digit = mean_superposition(load_split("train", task.env_kwargs.get("mnist_dir")).images) / 2

    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        from pomdp_plan_bench.envs.smnist.env import ACTION_SCALE

        pixels = np.asarray(context.observations["pixel"], dtype=np.float64).reshape(-1)
        if pixels.size != 2 * 784:
            raise AgentError(f"agent 'second-digit': a context of {pixels.size} pixels is not two 28x28 digits.")
        target = np.clip(pixels[784:] + self.mean_digit, 0.0, 2.0)
        return Plan(actions=(target / ACTION_SCALE).astype(np.float32).reshape(-1, 1))


def smnist(task: TaskSpec, checkpoint: Path | None, seed: int) -> SecondDigitOnly:
    """Factory of the second-digit planner (`--agent pomdp_plan_bench.agents.second_digit:smnist`); takes no checkpoint."""
    _no_checkpoint("second-digit", checkpoint)
    return SecondDigitOnly(task)
