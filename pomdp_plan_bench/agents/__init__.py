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

from pomdp_plan_bench.flat_layout import LAYOUTS as _LAYOUTS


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


@dataclass(frozen=True)
class LibraryAgent:
    """A policy format of another library, named ``KIND`` or ``KIND:ARG`` on the command line
    (`pomdp_plan_bench.agents.library_policies` loads it from ``--checkpoint``)."""

    kind: str
    argument: str  # what ARG is
    default: str | None  # ARG when it is left out (None: it is required)
    summary: str
    choices: tuple[str, ...] = ()  # the values ARG may take (empty: any identifier)

    def target(self, arg: str) -> str:
        """The "module:factory" string of ``KIND:arg`` (``arg`` "" for ``KIND`` alone)."""
        from pomdp_plan_bench.errors import AgentError

        arg = arg or (self.default or "")
        if not arg.isidentifier() or (self.choices and arg not in self.choices):
            example = f"{self.kind}:{self.default or 'PPO'}"
            raise AgentError(f"agent {self.kind}:{arg!r} needs {self.argument}, e.g. --agent {example}.")
        return f"pomdp_plan_bench.agents.library_policies:{self.kind}_{arg}"


LIBRARY_AGENTS: dict[str, LibraryAgent] = {
    a.kind: a
    for a in (
        LibraryAgent(
            "sb3", "the algorithm class (PPO, RecurrentPPO, DQN, ...)", None, "a Stable-Baselines3 model .zip"
        ),
        LibraryAgent(
            "torchscript", "a flat layout (flat_float or flat)", "flat_float", "a torch.jit.save policy", _LAYOUTS
        ),
        LibraryAgent(
            "d3rlpy", "a flat layout (flat_float or flat)", "flat_float", "d3rlpy's save_policy TorchScript", _LAYOUTS
        ),
    )
}

__all__ = ["LIBRARY_AGENTS", "REFERENCE_AGENTS", "LibraryAgent", "ReferenceAgent"]
