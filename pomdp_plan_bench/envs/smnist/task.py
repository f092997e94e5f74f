"""The task spec of SMNIST (section 5.2): how `pomdp-bench score` scores an SMNIST episode."""

from __future__ import annotations

from typing import Any

import gymnasium

from pomdp_plan_bench.task import EpisodeTrace, MetricDef, Task


class SMNISTTask(Task):
    """Pixel MSE and PSNR (peak 2) of the plan against y = x1 + x2, and pair identification accuracy
    (the plan is strictly nearer to its own y than to 99 distractor pairs' superpositions), as the
    env reports them in its final info (``smnist.metrics``).

    The plan must cover all 784 pixels: a shorter plan fails the episode. PSNR is capped at
    100 dB so that one perfect plan (+inf dB) does not make the mean infinite.
    """

    name = "smnist"
    title = "Superimposed MNIST"
    full_plan = True
    metrics = (
        MetricDef("mse", "MSE", False, 4.0),  # predictions and targets lie in [0, 2]
        MetricDef("psnr", "PSNR", True, 0.0),  # the PSNR (peak 2) of the worst MSE 4
        MetricDef("pair_accuracy", "Pair acc.", True, 0.0),
    )
    # The normalized score uses pair identification: MSE rewards a blurry mean digit (the memoryless
    # agent's constant plan is 88 % of the way from random to oracle in MSE, 1 % in pair accuracy).
    primary = "pair_accuracy"
    context_oracle = "pomdp_plan_bench.agents.context_oracle:smnist"
    memoryless = "pomdp_plan_bench.agents.memoryless:smnist"
    PSNR_CAP = 100.0

    def plan_horizon(self, env: gymnasium.Env) -> int:
        smnist: Any = env.unwrapped  # an SMNISTEnv
        return int(smnist.plan_length)

    def episode_metrics(self, trace: EpisodeTrace) -> dict[str, float]:
        info = trace.final_info
        return {
            "mse": float(info["plan_mse"]),
            "psnr": float(min(info["plan_psnr"], self.PSNR_CAP)),
            "pair_accuracy": float(bool(info["pair_identified"])),
        }


TASK = SMNISTTask()
