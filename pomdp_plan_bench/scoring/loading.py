"""Resolve an agent string (a reference name or "module:factory") into a ready agent."""
from __future__ import annotations

import hashlib
import importlib
from dataclasses import dataclass
from pathlib import Path

from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.scoring.protocol import Agent, TaskSpec


@dataclass(frozen=True)
class LoadedAgent:
    """An agent plus what the harness must know about it."""

    name: str  # the agent string as given
    agent: Agent
    privileged: bool  # True only for reference agents that opted into the privileged channel


def load_agent(agent: str, task: TaskSpec, checkpoint: str | Path | None, seed: int) -> LoadedAgent:
    """Build the agent named by `agent` for `task`; raise AgentError naming the agent and the problem."""
    from pomdp_plan_bench.agents import REFERENCE_AGENTS

    if agent in REFERENCE_AGENTS:
        ref = REFERENCE_AGENTS[agent]
        target, privileged = ref.factory, ref.privileged
    elif ":" in agent:
        target, privileged = agent, False  # user agents never get the privileged channel
    else:
        raise AgentError(
            f"agent {agent!r} is neither a reference agent ({', '.join(REFERENCE_AGENTS)}) nor a "
            f"'module:factory' string; pass e.g. --agent my_pkg.planner:make."
        )
    factory = _import_factory(agent, target)
    ckpt = None
    if checkpoint is not None:
        ckpt = Path(checkpoint)
        if not ckpt.exists():
            raise AgentError(f"agent {agent!r}: checkpoint {ckpt} does not exist; pass the path of a checkpoint file.")
    try:
        built = factory(task, ckpt, seed)
    except AgentError:
        raise
    except Exception as e:  # anything a user factory raises: name it with the agent
        what = f"could not load checkpoint {ckpt}" if ckpt is not None else "the factory failed"
        raise AgentError(f"agent {agent!r}: {what}: {type(e).__name__}: {e}") from e
    if not callable(getattr(built, "plan", None)):
        raise AgentError(
            f"agent {agent!r}: the factory returned a {type(built).__name__}, which has no plan(context, "
            f"observation, goal) method; return an object implementing pomdp_plan_bench.scoring.Agent."
        )
    if privileged and not callable(getattr(built, "plan_privileged", None)):
        raise AgentError(f"reference agent {agent!r} opted into the privileged channel but has no plan_privileged method.")
    return LoadedAgent(name=agent, agent=built, privileged=privileged)


def _import_factory(agent: str, target: str):
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise AgentError(f"agent {agent!r}: {target!r} is not of the form 'module:factory'.")
    try:
        module = importlib.import_module(module_name)
    except Exception as e:
        raise AgentError(f"agent {agent!r}: module {module_name!r} does not import ({type(e).__name__}: {e}); "
                         f"check the spelling and that the package is installed or on PYTHONPATH.") from e
    factory = module
    for part in attr.split("."):
        factory = getattr(factory, part, None)
        if factory is None:
            raise AgentError(f"agent {agent!r}: module {module_name!r} has no attribute {attr!r}; "
                             f"name a factory function factory(task, checkpoint, seed) -> Agent.")
    if not callable(factory):
        raise AgentError(f"agent {agent!r}: {target} is a {type(factory).__name__}, not a callable factory.")
    return factory


def file_sha256(path: str | Path) -> str:
    """sha256 of a file, or of a folder's files (relative paths and bytes, in sorted order)."""
    path = Path(path)
    h = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for f in files:
        if path.is_dir():
            h.update(str(f.relative_to(path)).encode() + b"\0")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()
