"""Resolve an agent string (a reference name, a library format such as sb3:PPO, or "module:factory") into a ready agent."""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.scoring.protocol import Agent, TaskSpec

if TYPE_CHECKING:
    from pomdp_plan_bench.scoring.tasks import Task


@dataclass(frozen=True)
class LoadedAgent:
    """An agent plus what the harness must know about it."""

    name: str  # the agent string as given
    agent: Agent
    privileged: bool  # True only for reference agents that opted into the privileged channel


def resolve_agent(agent: str, task: Task | None = None) -> tuple[str, bool]:
    """The "module:factory" behind an agent string and whether it gets the privileged channel.

    Reference agents whose planner depends on the family (context-oracle, memoryless, walker) are
    looked up in the task spec; a "module:factory" string is the user's own (never privileged).
    """
    from pomdp_plan_bench.agents import LIBRARY_AGENTS, REFERENCE_AGENTS

    kind, _, arg = agent.partition(":")
    if kind in LIBRARY_AGENTS:  # another library's saved policy: sb3:PPO, torchscript, d3rlpy
        return LIBRARY_AGENTS[kind].target(arg), False
    if agent in REFERENCE_AGENTS:
        ref = REFERENCE_AGENTS[agent]
        if ref.factory is not None:
            return ref.factory, ref.privileged
        target = task.reference(agent) if task is not None else None
        if target is None:
            family = task.name if task is not None else "unknown"
            raise AgentError(
                f"agent {agent!r} has no planner for task family {family!r}; its task spec declares "
                f"none (Task.{agent.replace('-', '_')})."
            )
        return target, ref.privileged
    if ":" in agent:
        return agent, False  # user agents never get the privileged channel
    raise AgentError(
        f"agent {agent!r} is neither a reference agent ({', '.join(REFERENCE_AGENTS)}), another library's "
        f"policy ({', '.join(LIBRARY_AGENTS)}: e.g. sb3:PPO, torchscript, d3rlpy) nor a 'module:factory' "
        f"string; pass e.g. --agent my_pkg.planner:make."
    )


def check_checkpoint(agent: str, checkpoint: str | Path | None) -> Path | None:
    """The checkpoint as a Path; AgentError if it is given but missing."""
    if checkpoint is None:
        return None
    ckpt = Path(checkpoint)
    if not ckpt.is_file():
        raise AgentError(
            f"agent {agent!r}: checkpoint {ckpt} does not exist or is not a file; pass the path of a checkpoint file."
        )
    return ckpt


def build_agent(agent: str, target: str, task: TaskSpec, checkpoint: Path | None, seed: int) -> Agent:
    """Import `target` ("module:factory") and build the agent; AgentError naming `agent` if it fails."""
    factory = _import_factory(agent, target)
    try:
        built = factory(task, checkpoint, seed)
    except AgentError:
        raise
    except Exception as e:  # anything a user factory raises: name it with the agent
        what = f"could not load checkpoint {checkpoint}" if checkpoint is not None else "the factory failed"
        raise AgentError(f"agent {agent!r}: {what}: {type(e).__name__}: {e}") from e
    if not callable(getattr(built, "plan", None)):
        raise AgentError(
            f"agent {agent!r}: the factory returned a {type(built).__name__}, which has no plan(context, "
            f"observation, goal) method; return an object implementing pomdp_plan_bench.scoring.Agent."
        )
    return built


def load_agent(agent: str, task: TaskSpec, checkpoint: str | Path | None, seed: int) -> LoadedAgent:
    """Build the agent named by `agent` for `task` in this process (the oracle, `render`, tests); raise
    AgentError naming the agent and the problem. `score` runs non-privileged agents in their own process."""
    from pomdp_plan_bench.scoring.tasks import task_for

    target, privileged = resolve_agent(agent, task_for(task.env_id))
    built = build_agent(agent, target, task, check_checkpoint(agent, checkpoint), seed)
    if privileged and not callable(getattr(built, "plan_privileged", None)):
        raise AgentError(
            f"reference agent {agent!r} opted into the privileged channel but has no plan_privileged method."
        )
    return LoadedAgent(name=agent, agent=built, privileged=privileged)


def _import_factory(agent: str, target: str):
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise AgentError(f"agent {agent!r}: {target!r} is not of the form 'module:factory'.")
    try:
        module = importlib.import_module(module_name)
    except Exception as e:
        raise AgentError(
            f"agent {agent!r}: module {module_name!r} does not import ({type(e).__name__}: {e}); "
            f"check the spelling and that the package is installed or on PYTHONPATH."
        ) from e
    factory: Any = module
    for part in attr.split("."):
        factory = getattr(factory, part, None)
        if factory is None:
            raise AgentError(
                f"agent {agent!r}: module {module_name!r} has no attribute {attr!r}; "
                f"name a factory function factory(task, checkpoint, seed) -> Agent."
            )
    if not callable(factory):
        raise AgentError(f"agent {agent!r}: {target} is a {type(factory).__name__}, not a callable factory.")
    return factory
