"""The null Diffuser: the same planner with no memory, conditioned on the current observation and goal only.

It is the memoryless baseline of Table 1: whatever it gets right, it gets without the context.
"""

from __future__ import annotations

from dataclasses import replace

from pomdiffuser.pomdiffuser import POMDiffuser, POMDiffuserConfig


class NullDiffuser(POMDiffuser):
    """`POMDiffuser` whose memory is a single token of the current observation (the context is ignored)."""

    def __init__(self, config: POMDiffuserConfig) -> None:
        super().__init__(replace(config, memory=None))
