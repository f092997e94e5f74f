"""The task spec of BlindColorMatching (section 5.4): how `pomdp-bench score` scores an episode."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from pomdp_plan_bench.task import EpisodeTrace, MetricDef, Task


class BCMTask(Task):
    """Success (all 3 cubes on their tiles), cubes placed and return, from the final info."""

    name = "bcm"
    title = "Blind Color Matching"
    metrics = (
        MetricDef("success", "Success", True, 0.0),
        MetricDef("placed", "Cubes placed", True, 0.0),
        MetricDef("return", "Return", True, 0.0),
    )
    primary = "success"
    context_oracle = "pomdp_plan_bench.agents.context_oracle:bcm"
    memoryless = "pomdp_plan_bench.agents.memoryless:bcm"
    # Plan mode replays the expert's run at reset; the oracle plays the rest of that same run.
    oracle = "pomdp_plan_bench.agents.oracle:replay_expert_tail"

    def plan_horizon(self, env: gymnasium.Env) -> int:
        bcm: Any = env.unwrapped  # a BlindColorMatchingEnv
        return int(bcm.horizon)

    def episode_metrics(self, trace: EpisodeTrace) -> dict[str, float]:
        placed = np.asarray(trace.final_info["placed"])
        n_placed = float(np.sum(placed)) if placed.ndim else float(placed)
        n_cubes = placed.size if placed.ndim else 3
        return {"success": float(n_placed >= n_cubes), "placed": n_placed, "return": float(np.sum(trace.rewards))}

    def public_test_episodes(self, env_kwargs: dict) -> int | None:
        from pomdp_plan_bench.envs.bcm.configurations import split_indices

        return len(split_indices("test"))


TASK = BCMTask()
