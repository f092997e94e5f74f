"""Scoring: the agent protocol, the per-task evaluation protocol, normalized scores, the leaderboard."""

from pomdp_plan_bench.scoring.protocol import (
    Agent,
    AgentFactory,
    Plan,
    Privileged,
    TaskSpec,
)
from pomdp_plan_bench.scoring.references import normalized_score, reference_scores
from pomdp_plan_bench.scoring.tasks import MetricDef, Task

__all__ = [
    "Agent",
    "AgentFactory",
    "MetricDef",
    "Plan",
    "Privileged",
    "Task",
    "TaskSpec",
    "normalized_score",
    "reference_scores",
]
