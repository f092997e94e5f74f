"""Scoring: the agent protocol, the per-task evaluation protocol, normalized scores, the leaderboard."""
from pomdp_plan_bench.scoring.protocol import (
    Agent,
    AgentFactory,
    Plan,
    Privileged,
    TaskSpec,
)
from pomdp_plan_bench.scoring.references import normalized_score, reference_scores

__all__ = ["Agent", "AgentFactory", "Plan", "Privileged", "TaskSpec", "normalized_score", "reference_scores"]
