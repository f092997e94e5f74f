"""The selective scan with `torch.compile`d blocks of steps (the SSM's "compiled" backend).

The same recurrence and hand-written backward as `selective_scan.py`, but each run of `BLOCK`
consecutive steps is one compiled function: inductor fuses the block's elementwise chain (decay,
update, read-out) into a few C++ loops over (B, d, N), so a step no longer costs one pass over
memory per operation. On this project's 2-core CPU that made the scan several times faster than
the eager "fused" loop (docs/results.md, training speed); the first call of each shape compiles
(seconds to a minute, cached on disk by inductor).

Only a scan that needs gradients is compiled: sampling and scoring run the eager loop, whose
result equals this one to float32 rounding. Where compilation fails (no C++ compiler, an
unsupported platform) the scan warns once and runs the eager loop, so training still works.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import torch

from pomdiffuser.layers import compile_opaque, gc_paused, seal_for_compile

BLOCK = 8  # steps per compiled call: long enough to fuse, short enough to compile in seconds


def _forward_block(
    h: torch.Tensor, delta: torch.Tensor, a: torch.Tensor, du: torch.Tensor, b: torch.Tensor, c: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """T steps from state h (B, d, N): the last state and the outputs y (B, T, d)."""
    ys = []
    for i in range(delta.shape[1]):
        h = torch.exp(delta[:, i, :, None] * a) * h + du[:, i, :, None] * b[:, i, None, :]
        ys.append((h * c[:, i, None, :]).sum(-1))
    return h, torch.stack(ys, 1)


def _states_block(
    h: torch.Tensor, delta: torch.Tensor, a: torch.Tensor, du: torch.Tensor, b: torch.Tensor
) -> list[torch.Tensor]:
    """The T states after h, recomputed for the backward."""
    hs = []
    for i in range(delta.shape[1]):
        h = torch.exp(delta[:, i, :, None] * a) * h + du[:, i, :, None] * b[:, i, None, :]
        hs.append(h)
    return hs


def _backward_block(
    g_h: torch.Tensor,
    g_y: torch.Tensor,
    c: torch.Tensor,
    b: torch.Tensor,
    hs: list[torch.Tensor],
    h0: torch.Tensor,
    delta: torch.Tensor,
    a: torch.Tensor,
    g_a_rows: torch.Tensor,
) -> tuple[torch.Tensor, ...]:
    """The reverse recurrence over one block (the formulas of `selective_scan._backward_loop`).

    Only reductions over the state axis N happen here; the ones over the channels d (the gradients
    of B and C) are batched matrix products after the block, since a kernel that reduces over both
    axes does not vectorize.
    """
    steps = delta.shape[1]
    g_hs, g_du, g_dd = [], [], []
    for i in range(steps - 1, -1, -1):
        decay = torch.exp(delta[:, i, :, None] * a)
        h_prev = hs[i - 1] if i > 0 else h0
        g_h = g_h + g_y[:, i, :, None] * c[:, i, None, :]
        g_hs.append(g_h)
        g_du.append((g_h * b[:, i, None, :]).sum(-1))
        g_x = g_h * h_prev * decay
        g_dd.append((g_x * a).sum(-1))
        g_a_rows = g_a_rows + g_x * delta[:, i, :, None]
        g_h = g_h * decay

    def stack(xs: list[torch.Tensor]) -> torch.Tensor:
        return torch.stack(xs[::-1], 1)

    return g_h, stack(g_hs), stack(g_du), stack(g_dd), g_a_rows


def _channel_sum(x: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
    """sum_d x[b, t, d] states[b, t, d, n] for x (B, T, d), states (B, T, d, N), as one bmm."""
    bsz, steps, d, n = states.shape
    return torch.bmm(x.reshape(bsz * steps, 1, d), states.reshape(bsz * steps, d, n)).reshape(bsz, steps, n)


class _Compiled:
    """The three block functions, compiled on first use; `broken` holds why compilation failed."""

    def __init__(self) -> None:
        self.fns: tuple[Callable[..., Any], ...] | None = None
        self.broken: str | None = None

    def get(self) -> tuple[Callable[..., Any], ...]:
        if self.fns is None:
            seal_for_compile()
            self.fns = tuple(torch.compile(f, dynamic=False) for f in (_forward_block, _states_block, _backward_block))
        return self.fns


COMPILED = _Compiled()


def _blocks(length: int) -> list[tuple[int, int]]:
    return [(lo, min(lo + BLOCK, length)) for lo in range(0, length, BLOCK)]


class CompiledSelectiveScan(torch.autograd.Function):
    """(u, Δ (B, L, d); A (d, N); B, C (B, L, N); h0 (B, d, N)) -> (y (B, L, d), h_L (B, d, N))."""

    @staticmethod
    def forward(ctx, u, delta, a, b, c, h0):
        fwd, _, _ = COMPILED.get()
        u, delta, b, c, h0 = (x.contiguous() for x in (u, delta, b, c, h0))
        du = delta * u
        starts, ys = [], []
        h = h0
        with gc_paused():
            for lo, hi in _blocks(u.shape[1]):
                starts.append(h)
                h, y = fwd(h, delta[:, lo:hi], a, du[:, lo:hi], b[:, lo:hi], c[:, lo:hi])
                ys.append(y)
        ctx.save_for_backward(u, delta, a, b, c, *starts)
        return torch.cat(ys, 1), h

    @staticmethod
    def backward(ctx, g_y, g_last):
        _, states, bwd = COMPILED.get()
        u, delta, a, b, c, *starts = ctx.saved_tensors
        g_y = torch.zeros_like(u) if g_y is None else g_y.contiguous()
        g_h = torch.zeros_like(starts[0]) if g_last is None else g_last
        du = delta * u
        g_a_rows = torch.zeros_like(starts[0])
        parts = []
        with gc_paused():
            for k, (lo, hi) in reversed(list(enumerate(_blocks(u.shape[1])))):
                sl = slice(lo, hi)
                hs = states(starts[k], delta[:, sl], a, du[:, sl], b[:, sl])
                g_h, g_hs, g_du, g_dd, g_a_rows = bwd(
                    g_h, g_y[:, sl], c[:, sl], b[:, sl], hs, starts[k], delta[:, sl], a, g_a_rows
                )
                g_c = _channel_sum(g_y[:, sl], torch.stack(hs, 1))  # y_t = h_t C_t
                g_b = _channel_sum(du[:, sl], g_hs)  # h_t gets (Δ_t u_t) B_t
                parts.append((g_c, g_du, g_b, g_dd))
        g_c, g_du, g_b, g_dd = (torch.cat([p[j] for p in reversed(parts)], 1) for j in range(4))
        return g_du * delta, g_dd + g_du * u, g_a_rows.sum(0), g_b, g_c, g_h


@compile_opaque  # an outer torch.compile (the [run] compile option) must not trace into it
def compiled_selective_scan(
    u: torch.Tensor,
    delta: torch.Tensor,
    a: torch.Tensor,
    b: torch.Tensor,
    c: torch.Tensor,
    h0: torch.Tensor,
    eager: Callable[..., tuple[torch.Tensor, torch.Tensor]],
) -> tuple[torch.Tensor, torch.Tensor]:
    """The compiled scan where it needs gradients and compiles; else `eager(u, delta, a, b, c, h0)`."""
    needs_grad = torch.is_grad_enabled() and any(x.requires_grad for x in (u, delta, a, b, c, h0))
    if not needs_grad or COMPILED.broken is not None:
        return eager(u, delta, a, b, c, h0)
    try:
        return CompiledSelectiveScan.apply(u, delta, a, b, c, h0)
    except Exception as e:  # noqa: BLE001 - inductor raises many types (no compiler, codegen, platform)
        COMPILED.broken = f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
        warnings.warn(
            f"SSM backend 'compiled': torch.compile failed ({COMPILED.broken}); running the eager "
            "'fused' scan instead (same results, slower). Install a C++ compiler for inductor, or set "
            "[model.memory_args] backend = 'fused' to silence this.",
            RuntimeWarning,
            stacklevel=2,
        )
        return eager(u, delta, a, b, c, h0)
