"""The interface every memory encoder shares, and the record it returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import nn


@dataclass(frozen=True)
class MemoryTokens:
    """What the planner cross-attends to: M tokens per batch row and which of them are real."""

    tokens: torch.Tensor  # (B, M, E)
    mask: torch.Tensor  # (B, M) bool, True = attend
    # (M,) int64: how many steps before the present each token's step is (0: the current observation),
    # for a memory with one token per step; -1 for tokens of no step (the goal). None: not per step.
    ago: torch.Tensor | None = None

    def append(self, extra: torch.Tensor) -> MemoryTokens:
        """Add always-valid tokens (B, K, E), e.g. the goal token."""
        valid = torch.ones(extra.shape[:2], dtype=torch.bool, device=extra.device)
        ago = None
        if self.ago is not None:
            ago = torch.cat([self.ago, torch.full((extra.shape[1],), -1, dtype=torch.long, device=extra.device)])
        return MemoryTokens(torch.cat([self.tokens, extra], dim=1), torch.cat([self.mask, valid], dim=1), ago)


def step_tokens(outputs: torch.Tensor, mask: torch.Tensor) -> MemoryTokens:
    """Every step's output (B, L, E) as a token, each with its steps before the present."""
    ago = torch.arange(outputs.shape[1] - 1, -1, -1, device=outputs.device)
    return MemoryTokens(outputs, mask, ago)


class Memory(nn.Module):
    """A memory encoder over the (o_t, a_{t-1}) sequence.

    - `sequence(obs, prev_actions, mask) -> (outputs (B, L, E), state)`: causal per-step outputs
      (output t depends on steps <= t only) and, for a memory that can step, the state after step L.
    - `forward(obs, prev_actions, mask) -> MemoryTokens`: the tokens the planner attends to.
    Padded steps (mask False, left padding) never change a real step's output.

    What a memory can do, it declares (the model reads these, never the memory's type or config):

    - `can_step`: its planner tokens are a state's, so `prefill` then `step(obs_t, prev_action_t,
      state) -> (tokens, state)` continue a context in O(1) per step (`prev_action_t = None` for an
      episode's first step); such a memory also provides `initial_state(batch_size, device)`.
    - `tokens_per_step`: its tokens are one per context step, each with `ago` (its steps before the
      present), which a planner that reads token steps (the denoiser's `time_period`) needs.
    """

    d_model: int

    @property
    def can_step(self) -> bool:
        """Whether `prefill` and `step` continue the belief in O(1) per step (default: no)."""
        return False

    @property
    def tokens_per_step(self) -> bool:
        """Whether the planner tokens are one per context step, each with its `ago` (default: no)."""
        return False

    def sequence(self, obs: torch.Tensor, prev_actions: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, Any]:
        raise NotImplementedError

    def forward(self, obs: torch.Tensor, prev_actions: torch.Tensor, mask: torch.Tensor) -> MemoryTokens:
        raise NotImplementedError

    def prefill(self, obs: torch.Tensor, prev_actions: torch.Tensor, mask: torch.Tensor) -> tuple[MemoryTokens, Any]:
        """A memory that can step: encode a context in parallel and return the tokens and the state to `step` from."""
        self.check_can_step()
        out, state = self.sequence(obs, prev_actions, mask)
        last = out[:, -1:]
        return MemoryTokens(last, torch.ones(last.shape[:2], dtype=torch.bool, device=last.device)), state

    def check_can_step(self) -> None:
        """Refuse to prefill or step a memory whose planner tokens a state update cannot give."""
        if not self.can_step:
            raise TypeError(
                f"{type(self).__name__} cannot step (a Transformer, or step_tokens = true): it has no "
                "state to step from; call it on the window."
            )


class RecurrentMemory(Memory):
    """A memory with a state (GRU, SSM): it can step, unless its config's `step_tokens` hands the
    planner every step's output instead (then no state holds the tokens)."""

    config: Any  # a config with a `step_tokens` field

    @property
    def can_step(self) -> bool:
        return not self.config.step_tokens

    @property
    def tokens_per_step(self) -> bool:
        return bool(self.config.step_tokens)
