"""GRU memory (RNN-POMDiffuser): the belief h_t = GRU(h_{t-1}, [o_t, a_{t-1}]) (eq. 5), O(1) per update."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from pomdiffuser.batch import prev_action_valid
from pomdiffuser.layers import ActionSpec, ObsActionEmbedding, gc_paused, step_prev_action
from pomdiffuser.memory.base import MemoryTokens, RecurrentMemory, step_tokens


@dataclass(frozen=True)
class GRUMemoryConfig:
    d_model: int = 64
    num_layers: int = 1
    # True: the planner attends to every step's output, one token per step as with the Transformer
    # memory, instead of the final belief only; the memory then runs over the whole window at each
    # plan (no O(1) `step`). For comparing memories under one per-step planner mask (SMNIST).
    step_tokens: bool = False


def gru_cell(gi: torch.Tensor, h: torch.Tensor, w_hh: torch.Tensor, b_hh: torch.Tensor) -> torch.Tensor:
    """One GRU update (PyTorch's gate order r, z, n) given the input projection gi = W_ih x + b_ih (B, 3H)."""
    gh = torch.addmm(b_hh, h, w_hh.t())
    i_r, i_z, i_n = gi.chunk(3, dim=-1)
    h_r, h_z, h_n = gh.chunk(3, dim=-1)
    r = torch.sigmoid(i_r + h_r)
    z = torch.sigmoid(i_z + h_z)
    n = torch.tanh(i_n + r * h_n)
    return n + z * (h - n)  # (1 - z) n + z h


class GRUMemory(RecurrentMemory):
    """Multi-layer GRU over the context; its token is the final belief (M = 1).

    The weights are an `nn.GRU`'s (same names and equations), but the time loop is ours: the input
    projection of all steps is one matmul, then a loop over `unbind`ed steps. PyTorch's CPU RNN
    slices x[:, t] per step, and each slice's backward writes a full-length zero tensor, so its
    backward is O(L²) (measured 43x from L=512 to 4096). Padded steps keep the previous state
    (torch.where on the mask), so the belief equals that of the unpadded context.
    """

    def __init__(self, obs_dim: int, action: ActionSpec, config: GRUMemoryConfig = GRUMemoryConfig()) -> None:
        super().__init__()
        self.config = config
        self.d_model = config.d_model
        self.embed = ObsActionEmbedding(obs_dim, action, config.d_model)
        self.gru = nn.GRU(config.d_model, config.d_model, num_layers=config.num_layers, batch_first=True)
        self.norm = nn.LayerNorm(config.d_model)

    def _layer(self, i: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        g = self.gru
        return (
            getattr(g, f"weight_ih_l{i}"),
            getattr(g, f"bias_ih_l{i}"),
            getattr(g, f"weight_hh_l{i}"),
            getattr(g, f"bias_hh_l{i}"),
        )

    def initial_state(self, batch_size: int, device: torch.device | str) -> torch.Tensor:
        return torch.zeros(self.config.num_layers, batch_size, self.d_model, device=device)

    def sequence(
        self, obs: torch.Tensor, prev_actions: torch.Tensor, mask: torch.Tensor, state: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.embed(obs, prev_actions, prev_action_valid(mask))  # (B, L, E)
        state = state if state is not None else self.initial_state(x.shape[0], x.device)
        keep = mask[..., None].unbind(1)
        finals = []
        for i in range(self.config.num_layers):
            w_ih, b_ih, w_hh, b_hh = self._layer(i)
            gi = torch.addmm(b_ih, x.reshape(-1, x.shape[-1]), w_ih.t()).reshape(*x.shape[:2], -1)
            h = state[i]
            outs = []
            with gc_paused():
                for gi_t, m_t in zip(gi.unbind(1), keep):
                    h = torch.where(m_t, gru_cell(gi_t, h, w_hh, b_hh), h)
                    outs.append(h)
            x = torch.stack(outs, dim=1)
            finals.append(h)
        out = torch.where(mask[..., None], x, torch.zeros_like(x))
        return self.norm(out), torch.stack(finals)

    def forward(self, obs: torch.Tensor, prev_actions: torch.Tensor, mask: torch.Tensor) -> MemoryTokens:
        if self.tokens_per_step:
            return step_tokens(self.sequence(obs, prev_actions, mask)[0], mask)
        return self.prefill(obs, prev_actions, mask)[0]

    def step(
        self, obs_t: torch.Tensor, prev_action_t: torch.Tensor | None, state: torch.Tensor
    ) -> tuple[MemoryTokens, torch.Tensor]:
        self.check_can_step()
        b = obs_t.shape[0]
        prev, valid = step_prev_action(self.embed.act.action, prev_action_t, b, obs_t.device)
        x = self.embed(obs_t, prev, valid)  # (B, E)
        new = []
        for i in range(self.config.num_layers):
            w_ih, b_ih, w_hh, b_hh = self._layer(i)
            x = gru_cell(torch.addmm(b_ih, x, w_ih.t()), state[i], w_hh, b_hh)
            new.append(x)
        out = self.norm(x)[:, None]
        return MemoryTokens(out, torch.ones(b, 1, dtype=torch.bool, device=obs_t.device)), torch.stack(new)
