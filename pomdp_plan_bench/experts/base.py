"""The interface every scripted expert follows, and the lookup from an env to its expert."""

from __future__ import annotations

import importlib
from typing import Any, Protocol

import gymnasium as gym


class Expert(Protocol):
    """A scripted policy with privileged access to the env it is bound to."""

    def reset(self, env: gym.Env, seed: int | None = None) -> None:
        """Bind to `env` right after `env.reset`; may read privileged state from `env.unwrapped`."""

    def act(self, observation: Any, info: dict) -> Any:
        """The next action for the env's current state."""


def make_expert(env: gym.Env) -> Expert:
    """Instantiate the expert named by the env class attribute `expert_entry_point` ("module:Class")."""
    entry = getattr(env.unwrapped, "expert_entry_point", None)
    if entry is None:
        raise TypeError(f"{type(env.unwrapped).__name__} declares no expert_entry_point; it has no scripted expert.")
    module, _, name = entry.partition(":")
    return getattr(importlib.import_module(module), name)()
