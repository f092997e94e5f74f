"""Reference agents: random, oracle, context-oracle, memoryless and walker.

They fix the two ends of the normalized score (random = 0, oracle = 100) and bracket what memory is
worth: ``context-oracle`` plans from what the burn-in context revealed and nothing else, while
``memoryless`` plans from the current observation (and goal) alone. ``walker`` (mazes, closed loop)
is a wall-avoiding random walk: what a closed loop reaches without memory. Each is named on the command
line (``--agent oracle``) and resolved through :data:`REFERENCE_AGENTS`; only entries here can opt
into the harness's privileged channel (``privileged=True``). The planners that differ by task family
(context-oracle, memoryless, walker) are named by each family's task spec
(``pomdp_plan_bench.scoring.tasks.Task``), so a new family brings its own.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ReferenceAgent:
    """A built-in agent: its factory ("module:function", or None: the task spec names it per family)
    and whether it reads privileged state."""

    name: str
    factory: str | None
    privileged: bool
    summary: str


REFERENCE_AGENTS: dict[str, ReferenceAgent] = {
    a.name: a
    for a in (
        ReferenceAgent(
            "random",
            "pomdp_plan_bench.agents.random_agent:make",
            False,
            "uniformly random actions over the whole horizon (the lower reference)",
        ),
        ReferenceAgent(
            "oracle",
            "pomdp_plan_bench.agents.oracle:make",
            True,
            "the env's expert replayed on a twin of the episode (privileged; the upper reference)",
        ),
        ReferenceAgent("context-oracle", None, False, "exact planning from what the context revealed (no learning)"),
        ReferenceAgent("memoryless", None, False, "plans from the current observation and goal alone"),
        ReferenceAgent(
            "walker",
            None,
            False,
            "mazes, closed loop: a random step onto a floor neighbour, never straight back unless at a dead end",
        ),
    )
}

__all__ = ["REFERENCE_AGENTS", "ReferenceAgent"]
