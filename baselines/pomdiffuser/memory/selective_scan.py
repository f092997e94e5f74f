"""The selective scan as one autograd node with a hand-written backward (the SSM's "fused" backend).

    h_t = exp(Δ_t A) ⊙ h_{t-1} + (Δ_t u_t) ⊗ B_t,    y_t = h_t C_t        (per channel d, state N)

Recording this loop with autograd costs every (B, L, d, N) broadcast product a backward node and
keeps all of them alive; on CPU those products, not the recurrence, were most of an SSM training
step (profiled: ~0.21 s of 0.26 s at B=32, L=101, d=128, N=16). Here the forward runs the loop
without autograd and saves its inputs and the state every `chunk` steps, so activation memory is
O(L·d + L/chunk·d·N) instead of O(L·d·N); the backward recomputes the states one chunk at a time
(so they stay in cache and the cost per step does not grow with L) and runs the reverse recurrence
    g_{h_t} = g_{y_t} C_t + exp(Δ_{t+1} A) ⊙ g_{h_{t+1}}
with every per-step tensor of size (B, d, N), small enough to stay in cache.
"""

from __future__ import annotations

import torch

from pomdiffuser.layers import compile_opaque, gc_paused


def _states(
    u: torch.Tensor, delta: torch.Tensor, a: torch.Tensor, b: torch.Tensor, h0: torch.Tensor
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


def _forward_loop(
    u: torch.Tensor,
    delta: torch.Tensor,
    a: torch.Tensor,
    b: torch.Tensor,
    c: torch.Tensor,
    h0: torch.Tensor,
    chunk: int,
) -> tuple[list[torch.Tensor], list[torch.Tensor], torch.Tensor]:
    """The outputs y_t, the state at every `chunk`-th step (from h_0) and the last state."""
    h = h0
    ys, starts = [], []
    for t, (delta_t, du_t, b_t, c_t) in enumerate(
        zip(delta.unbind(1), (delta * u).unbind(1), b.unbind(1), c.unbind(1))
    ):
        if t % chunk == 0:
            starts.append(h)
        h = torch.addcmul(torch.exp(delta_t[:, :, None] * a) * h, du_t[:, :, None], b_t[:, None, :])
        ys.append(torch.bmm(h, c_t[:, :, None])[..., 0])
    return ys, starts, h


class SelectiveScan(torch.autograd.Function):
    """(u, Δ (B, L, d); A (d, N); B, C (B, L, N); h0 (B, d, N)) -> (y (B, L, d), h_L (B, d, N))."""

    @staticmethod
    def forward(ctx, u, delta, a, b, c, h0, chunk):
        # the per-step slices below feed bmm and addcmul: strided inputs would be copied every step
        u, delta, b, c, h0 = (x.contiguous() for x in (u, delta, b, c, h0))
        with gc_paused():  # L steps of new tensors: cyclic-GC passes would cost more as L grows
            ys, starts, h = _forward_loop(u, delta, a, b, c, h0, chunk)
        ctx.chunk = chunk
        ctx.save_for_backward(u, delta, a, b, c, *starts)
        return torch.stack(ys, dim=1), h

    @staticmethod
    def backward(ctx, g_y, g_last):
        u, delta, a, b, c, *starts = ctx.saved_tensors
        g_y = torch.zeros_like(u) if g_y is None else g_y.contiguous()
        g_h = torch.zeros_like(starts[0]) if g_last is None else g_last.clone()
        with gc_paused():
            g_du, g_delta_decay, g_a, g_b, g_c, g_h0 = _backward_loop(u, delta, a, b, c, starts, ctx.chunk, g_y, g_h)
        g_delta = g_delta_decay + g_du * u
        return g_du * delta, g_delta, g_a, g_b, g_c, g_h0, None


def _backward_loop(
    u: torch.Tensor,
    delta: torch.Tensor,
    a: torch.Tensor,
    b: torch.Tensor,
    c: torch.Tensor,
    starts: list[torch.Tensor],
    chunk: int,
    g_y: torch.Tensor,
    g_h: torch.Tensor,
) -> tuple[torch.Tensor, ...]:
    """The reverse recurrence, one chunk at a time from the last: the gradients of Δu, of Δ through
    the decay, of A, B, C and h_0."""
    length = u.shape[1]
    du = delta * u
    # sum over t of g_x Δ_t, kept per batch row: one in-place addcmul a step, summed over B at the
    # end (an einsum to (d, N) every step costs a copy per channel)
    g_a_rows = torch.zeros_like(starts[0])
    g_du, g_delta_decay, g_b, g_c = [None] * length, [None] * length, [None] * length, [None] * length
    for k in range(len(starts) - 1, -1, -1):
        lo, hi = k * chunk, min((k + 1) * chunk, length)
        # the chunk's states again, from its saved start: at most `chunk` of them are alive at once
        hs, decays = _states(u[:, lo:hi], delta[:, lo:hi], a, b[:, lo:hi], starts[k])
        for t in range(hi - 1, lo - 1, -1):
            i = t - lo
            g_y_t, c_t, b_t, h_t, h_prev, decay = g_y[:, t], c[:, t], b[:, t], hs[i + 1], hs[i], decays[i]
            g_h = torch.addcmul(g_h, g_y_t[:, :, None], c_t[:, None, :])  # y_t = h_t C_t
            g_c[t] = torch.bmm(g_y_t[:, None, :], h_t)[:, 0]
            g_du[t] = torch.bmm(g_h, b_t[:, :, None])[..., 0]
            g_b[t] = torch.bmm(du[:, t, None, :], g_h)[:, 0]
            g_x = g_h * h_prev * decay  # gradient of Δ_t A inside the exp, (B, d, N)
            g_delta_decay[t] = (g_x * a).sum(-1)
            g_a_rows.addcmul_(g_x, delta[:, t, :, None])
            g_h = g_h * decay
    stack = lambda xs: torch.stack(xs, dim=1)  # noqa: E731
    return stack(g_du), stack(g_delta_decay), g_a_rows.sum(0), stack(g_b), stack(g_c), g_h


@compile_opaque  # a hand-written autograd node: torch.compile would unroll its L-step loop, for nothing
def selective_scan(
    u: torch.Tensor,
    delta: torch.Tensor,
    a: torch.Tensor,
    b: torch.Tensor,
    c: torch.Tensor,
    h0: torch.Tensor,
    chunk: int = 64,
) -> tuple[torch.Tensor, torch.Tensor]:
    """y (B, L, d) and the last state (B, d, N) of the selective scan (module docstring).

    The forward keeps the state every `chunk` steps; the backward recomputes one chunk at a time.
    """
    return SelectiveScan.apply(u, delta, a, b, c, h0, chunk)
