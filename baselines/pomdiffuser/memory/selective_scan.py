"""The selective scan as one autograd node with a hand-written backward (the SSM's "fused" backend).

    h_t = exp(Δ_t A) ⊙ h_{t-1} + (Δ_t u_t) ⊗ B_t,    y_t = h_t C_t        (per channel d, state N)

Recording this loop with autograd costs every (B, L, d, N) broadcast product a backward node and
keeps all of them alive; on CPU those products, not the recurrence, were most of an SSM training
step (profiled: ~0.21 s of 0.26 s at B=32, L=101, d=128, N=16). Here the forward runs the loop
without autograd and saves only its inputs, so activation memory is O(L·d) instead of O(L·d·N); the
backward recomputes the states and runs the reverse recurrence
    g_{h_t} = g_{y_t} C_t + exp(Δ_{t+1} A) ⊙ g_{h_{t+1}}
with every per-step tensor of size (B, d, N), small enough to stay in cache.
"""
from __future__ import annotations

import torch


def _states(u: torch.Tensor, delta: torch.Tensor, a: torch.Tensor, b: torch.Tensor, h0: torch.Tensor
            ) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """[h_0, ..., h_L] and [exp(Δ_t A)] for t = 1..L."""
    du = (delta * u).unbind(1)
    hs, decays = [h0], []
    h = h0
    for delta_t, du_t, b_t in zip(delta.unbind(1), du, b.unbind(1)):
        decay = torch.exp(delta_t[:, :, None] * a)
        h = torch.addcmul(decay * h, du_t[:, :, None], b_t[:, None, :])
        hs.append(h)
        decays.append(decay)
    return hs, decays


class SelectiveScan(torch.autograd.Function):
    """(u, Δ (B, L, d); A (d, N); B, C (B, L, N); h0 (B, d, N)) -> (y (B, L, d), h_L (B, d, N))."""

    @staticmethod
    def forward(ctx, u, delta, a, b, c, h0):  # noqa: ANN001, ANN205 (autograd.Function signature)
        ctx.save_for_backward(u, delta, a, b, c, h0)
        h = h0
        ys = []
        for delta_t, du_t, b_t, c_t in zip(delta.unbind(1), (delta * u).unbind(1), b.unbind(1), c.unbind(1)):
            h = torch.addcmul(torch.exp(delta_t[:, :, None] * a) * h, du_t[:, :, None], b_t[:, None, :])
            ys.append(torch.bmm(h, c_t[:, :, None])[..., 0])
        return torch.stack(ys, dim=1), h

    @staticmethod
    def backward(ctx, g_y, g_last):  # noqa: ANN001, ANN205
        u, delta, a, b, c, h0 = ctx.saved_tensors
        hs, decays = _states(u, delta, a, b, h0)
        length = u.shape[1]
        g_y = torch.zeros_like(u) if g_y is None else g_y
        g_h = torch.zeros_like(h0) if g_last is None else g_last.clone()
        du = delta * u
        g_a = torch.zeros_like(a)
        g_du, g_delta_decay, g_b, g_c = [None] * length, [None] * length, [None] * length, [None] * length
        for t in range(length - 1, -1, -1):
            g_y_t, c_t, b_t, h_t, h_prev, decay = g_y[:, t], c[:, t], b[:, t], hs[t + 1], hs[t], decays[t]
            g_h = torch.addcmul(g_h, g_y_t[:, :, None], c_t[:, None, :])  # y_t = h_t C_t
            g_c[t] = torch.bmm(g_y_t[:, None, :], h_t)[:, 0]
            g_du[t] = torch.bmm(g_h, b_t[:, :, None])[..., 0]
            g_b[t] = torch.bmm(du[:, t, None, :], g_h)[:, 0]
            g_x = g_h * h_prev * decay  # gradient of Δ_t A inside the exp, (B, d, N)
            g_delta_decay[t] = (g_x * a).sum(-1)
            g_a += torch.einsum("bdn,bd->dn", g_x, delta[:, t])
            g_h = g_h * decay
        g_du_all = torch.stack(g_du, dim=1)
        g_delta = torch.stack(g_delta_decay, dim=1) + g_du_all * u
        g_u = g_du_all * delta
        return g_u, g_delta, g_a, torch.stack(g_b, dim=1), torch.stack(g_c, dim=1), g_h


def selective_scan(u: torch.Tensor, delta: torch.Tensor, a: torch.Tensor, b: torch.Tensor, c: torch.Tensor,
                   h0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """y (B, L, d) and the last state (B, d, N) of the selective scan (module docstring)."""
    return SelectiveScan.apply(u, delta, a, b, c, h0)
