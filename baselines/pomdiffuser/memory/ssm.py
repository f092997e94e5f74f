"""Selective state-space memory (SSM-POMDiffuser): a small Mamba-style block of our own (Gu & Dao, 2023).

h_t = exp(Δ_t A) h_{t-1} + Δ_t B_t u_t,   y_t = C_t h_t + D u_t   (eq. 1 with input-dependent Δ, B, C;
A diagonal), gated by SiLU(z) and preceded by an optional causal depthwise conv. Five scan backends
compute the same recurrence:

* "fused": one autograd node with a hand-written backward (`selective_scan.py`), the fastest eager
  backend on CPU at training size, with O(L·d) activation memory; "auto" picks it on CPU, except
  in a CPU training run long enough for "compiled" to pay back its compile (below);
* "sequential": autograd over a loop of `unbind`ed time steps (on CPU far faster in the backward
  pass than indexing x[:, t]);
* "compiled": the fused scan's recurrence in `torch.compile`d blocks of steps
  (`compiled_scan.py`), several times faster on CPU where inductor has a C++ compiler; only
  training compiles (sampling runs "fused"), and a failed compile falls back to "fused"; "auto"
  trains with it on CPU where a C++ compiler is found and the run has at least
  COMPILED_SCAN_MIN_STEPS steps (`prefer_compiled_scan`, called by the training loop);
* "parallel": a chunked log-space scan (Heinsen-style `logcumsumexp` inside chunks, a short loop
  over chunk boundaries); "auto" picks it off the CPU;
* "mamba": the CUDA kernel of the optional `mamba-ssm` package, on a GPU; "auto" picks it on CUDA
  where the package imports (else "parallel"). The kernel starts from a zero state, so a forward
  that continues from a state, and any forward off a GPU (e.g. scoring a GPU-trained checkpoint on
  CPU), runs the same recurrence with "fused" instead.

Under autocast (bf16 training) the scan itself runs in float32: the recurrence multiplies L decays,
which bf16's 8-bit mantissa would round away.

`step` is the O(1) belief update; it carries the conv window in its state, so
prefill (forward) then step equals one forward over the whole sequence.
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass
from functools import cache, partial
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from pomdiffuser.batch import prev_action_valid
from pomdiffuser.layers import ActionSpec, ObsActionEmbedding, compile_opaque, gc_paused, step_prev_action
from pomdiffuser.memory.base import MemoryTokens, RecurrentMemory, step_tokens
from pomdiffuser.memory.compiled_scan import compiled_selective_scan
from pomdiffuser.memory.odometry import check_odometry, odometry_rows, position_embedding, position_from_start
from pomdiffuser.memory.selective_scan import selective_scan
from pomdp_plan_bench.errors import InvalidModelConfig

BACKENDS = ("auto", "fused", "compiled", "sequential", "parallel", "mamba")
# the chunk length of the parallel scan, and of the fused scan's recomputation
SCAN_CHUNK = 64
# Compiling the scan costs ~15 s (inductor's cache warm) to a few minutes (cold, loaded 2 cores); the
# compiled scan saves about a third of an SSM memory's forward + backward, so it pays over this many steps.
COMPILED_SCAN_MIN_STEPS = 1000


class SSMState(NamedTuple):
    conv: torch.Tensor  # (B, d_inner, d_conv - 1): the last inputs the causal conv still needs
    ssm: torch.Tensor  # (B, d_inner, d_state)


def scan_sequential(log_a: torch.Tensor, b: torch.Tensor, h0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """h_t = exp(log_a_t) h_{t-1} + b_t over dim 1. log_a, b (B, L, ...); h0 (B, ...) -> (h (B, L, ...), h_L)."""
    a = torch.exp(log_a)
    h = h0
    hs = []
    with gc_paused():
        for a_t, b_t in zip(a.unbind(1), b.unbind(1)):
            h = torch.addcmul(b_t, a_t, h)  # one autograd node per step instead of two
            hs.append(h)
    return torch.stack(hs, dim=1), h


def scan_parallel(
    log_a: torch.Tensor, b: torch.Tensor, h0: torch.Tensor, chunk: int = 64
) -> tuple[torch.Tensor, torch.Tensor]:
    """The same recurrence as `scan_sequential`, in parallel within chunks of `chunk` steps.

    Inside a chunk h_t = e^{S_t} (h_start + sum_{s<=t} e^{-S_s} b_s) with S = cumsum(log_a). The sum is
    taken in log space (logcumsumexp of log|b| - S, positive and negative parts apart), so nothing
    overflows; chunking keeps |S| small, which bounds the float32 rounding of S_t + logcumsumexp.
    """
    bsz, length = b.shape[:2]
    rest = b.shape[2:]
    pad = (-length) % chunk
    if pad:  # a=1, b=0 at the end leaves every state, the last one included, unchanged
        log_a = torch.cat([log_a, log_a.new_zeros(bsz, pad, *rest)], dim=1)
        b = torch.cat([b, b.new_zeros(bsz, pad, *rest)], dim=1)
    n = log_a.shape[1] // chunk
    log_a = log_a.reshape(bsz, n, chunk, *rest)
    b = b.reshape(bsz, n, chunk, *rest)
    s = torch.cumsum(log_a, dim=2)  # (B, n, T, ...) <= 0
    tiny = torch.finfo(b.dtype).tiny * 1e8  # keeps log() finite (and its gradient) where a part is 0
    pos = torch.logcumsumexp(torch.log(b.clamp_min(0).clamp_min(tiny)) - s, dim=2)
    neg = torch.logcumsumexp(torch.log((-b).clamp_min(0).clamp_min(tiny)) - s, dim=2)
    intra = torch.exp(s + pos) - torch.exp(s + neg)  # state of each chunk when it starts from 0
    decay = torch.exp(s)  # (B, n, T, ...): product of a from the chunk start to t
    starts = []
    h = h0
    for c in range(n):  # L / chunk steps on (B, ...) tensors
        starts.append(h)
        h = decay[:, c, -1] * h + intra[:, c, -1]
    start = torch.stack(starts, dim=1)[:, :, None]  # (B, n, 1, ...)
    hs = (intra + decay * start).reshape(bsz, n * chunk, *rest)[:, :length]
    return hs, h


@cache
def mamba_available() -> bool:
    """Whether the optional mamba-ssm CUDA kernel imports (checked once per process)."""
    try:
        from mamba_ssm.ops.selective_scan_interface import selective_scan_fn  # noqa: F401
    except Exception:  # noqa: BLE001  # an ImportError, or a build of the package that fails to load its CUDA library
        return False
    return True


def cxx_available() -> bool:
    """Whether a C++ compiler that inductor can use is on the PATH ($CXX, c++, g++ or clang++)."""
    return any(shutil.which(c) for c in (os.environ.get("CXX", ""), "c++", "g++", "clang++") if c)


def prefer_compiled_scan(model: nn.Module, device: torch.device, steps: int) -> int:
    """Let every "auto" SSM block of `model` train with the "compiled" scan where that pays: on CPU,
    with a C++ compiler, for a run of at least COMPILED_SCAN_MIN_STEPS steps. Returns how many blocks.

    Nothing of this is saved: the checkpoint keeps "auto", and sampling runs "fused" either way.
    """
    if device.type != "cpu" or steps < COMPILED_SCAN_MIN_STEPS or not cxx_available():
        return 0
    blocks = [m for m in model.modules() if isinstance(m, SelectiveSSM) and m.backend == "auto"]
    for block in blocks:
        block.auto_training_backend = "compiled"
    return len(blocks)


def auto_backend(device: torch.device) -> str:
    """The scan "auto" runs on `device`: fused on CPU, mamba-ssm's kernel on CUDA where it imports, else parallel."""
    if device.type == "cpu":
        return "fused"
    if device.type == "cuda" and mamba_available():
        return "mamba"
    return "parallel"


@compile_opaque  # an opaque CUDA kernel: torch.compile runs it as it is
def mamba_selective_scan(
    u: torch.Tensor, delta: torch.Tensor, a: torch.Tensor, b: torch.Tensor, c: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The scan from a zero state with mamba-ssm's CUDA kernel: (y (B, L, d), h_L (B, d, N))."""
    try:
        from mamba_ssm.ops.selective_scan_interface import selective_scan_fn
    except ImportError as e:
        raise InvalidModelConfig(
            "SSM backend 'mamba' needs the optional CUDA package mamba-ssm (pip install mamba-ssm); "
            "or set backend = 'parallel' / 'auto'."
        ) from e
    # the kernel's layout is channels-first: u, delta (B, d, L); B, C (B, N, L)
    y, last = selective_scan_fn(
        u.transpose(1, 2).contiguous(),
        delta.transpose(1, 2).contiguous(),
        a.contiguous(),
        b.transpose(1, 2).contiguous(),
        c.transpose(1, 2).contiguous(),
        return_last_state=True,
    )
    return y.transpose(1, 2), last


class SelectiveSSM(nn.Module):
    """One Mamba mixer: in_proj -> causal depthwise conv -> SiLU -> selective scan -> gate -> out_proj."""

    def __init__(
        self,
        d_model: int,
        d_state: int = 16,
        expand: int = 2,
        d_conv: int = 4,
        dt_rank: int | None = None,
        dt_min: float = 1e-3,
        dt_max: float = 1e-1,
        backend: str = "auto",
        chunk: int = SCAN_CHUNK,
    ) -> None:
        super().__init__()
        if backend not in BACKENDS:
            raise InvalidModelConfig(f"SSM backend {backend!r} is unknown; expected one of {BACKENDS}.")
        if d_conv < 0:
            raise InvalidModelConfig(f"d_conv must be >= 0 (0 = no conv), got {d_conv}.")
        self.d_inner = expand * d_model
        self.d_state = d_state
        self.d_conv = d_conv
        self.backend = backend
        self.auto_training_backend: str | None = None  # what "auto" trains with on CPU (prefer_compiled_scan)
        self.chunk = chunk
        self.dt_rank = dt_rank or math.ceil(d_model / 16)
        self.in_proj = nn.Linear(d_model, 2 * self.d_inner, bias=False)
        # depthwise causal conv as a (d_inner, d_conv) weight: applied by hand so step() can reuse it
        self.conv_weight = nn.Parameter(torch.randn(self.d_inner, max(d_conv, 1)) / math.sqrt(max(d_conv, 1)))
        self.conv_bias = nn.Parameter(torch.zeros(self.d_inner))
        self.x_proj = nn.Linear(self.d_inner, self.dt_rank + 2 * d_state, bias=False)
        self.dt_proj = nn.Linear(self.dt_rank, self.d_inner)
        # Mamba's init: dt log-uniform in [dt_min, dt_max] through the softplus; A = -(1..N) (S4D-real)
        dt = torch.exp(torch.rand(self.d_inner) * (math.log(dt_max) - math.log(dt_min)) + math.log(dt_min))
        with torch.no_grad():
            self.dt_proj.bias.copy_(dt + torch.log(-torch.expm1(-dt)))
        self.A_log = nn.Parameter(torch.log(torch.arange(1, d_state + 1, dtype=torch.float32)).repeat(self.d_inner, 1))
        self.D = nn.Parameter(torch.ones(self.d_inner))
        self.out_proj = nn.Linear(self.d_inner, d_model, bias=False)

    def initial_state(self, batch_size: int, device: torch.device | str) -> SSMState:
        return SSMState(
            conv=torch.zeros(batch_size, self.d_inner, max(self.d_conv - 1, 0), device=device),
            ssm=torch.zeros(batch_size, self.d_inner, self.d_state, device=device),
        )

    def _resolve_backend(self, device: torch.device) -> str:
        if self.backend == "auto":
            if self.auto_training_backend is not None and device.type == "cpu":
                return self.auto_training_backend
            return auto_backend(device)
        if self.backend == "mamba" and device.type != "cuda":
            return "fused"
        return self.backend

    def _conv(self, x: torch.Tensor, conv_state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Causal depthwise conv of x (B, L, d) continuing from conv_state (B, d, K-1)."""
        if self.d_conv == 0:
            return x, conv_state
        full = torch.cat([conv_state, x.transpose(1, 2)], dim=2)  # (B, d, K-1+L)
        y = F.conv1d(full, self.conv_weight[:, None, :], self.conv_bias, groups=self.d_inner)  # (B, d, L)
        return y.transpose(1, 2), full[:, :, full.shape[2] - (self.d_conv - 1) :]

    def _ssm_inputs(self, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        dt, b, c = self.x_proj(u).split([self.dt_rank, self.d_state, self.d_state], dim=-1)
        return F.softplus(self.dt_proj(dt)), b, c

    def forward(
        self, x: torch.Tensor, mask: torch.Tensor | None = None, state: SSMState | None = None
    ) -> tuple[torch.Tensor, SSMState]:
        """x (B, L, E), mask (B, L) bool -> (y (B, L, E), state after step L). Padded steps leave the state alone."""
        bsz = x.shape[0]
        state = state if state is not None else self.initial_state(bsz, x.device)
        x_in, z = self.in_proj(x).chunk(2, dim=-1)
        if mask is not None:  # zero inputs: the conv window then sees what an unpadded run sees
            x_in = x_in * mask[..., None]
        x_c, conv_state = self._conv(x_in, state.conv)
        u = F.silu(x_c)
        delta, b, c = self._ssm_inputs(u)
        if mask is not None:  # Δ = 0: exp(0·A) = 1 and Δ·B·u = 0, the state passes through unchanged
            delta = delta * mask[..., None]
        a = -torch.exp(self.A_log)  # (d, N)
        y, h = self._scan(u, delta, a, b, c, state.ssm)
        y = y + self.D * u
        return self.out_proj(y * F.silu(z)), SSMState(conv_state, h)

    def _scan(
        self, u: torch.Tensor, delta: torch.Tensor, a: torch.Tensor, b: torch.Tensor, c: torch.Tensor, h0: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The selective scan with the resolved backend, in float32 also under autocast."""
        device_type = u.device.type
        if torch.is_autocast_enabled(device_type):
            with torch.autocast(device_type, enabled=False):
                return self._scan(u.float(), delta.float(), a.float(), b.float(), c.float(), h0.float())
        backend = self._resolve_backend(u.device)
        if backend == "mamba" and bool(h0.any()):
            backend = "fused"  # the kernel has no initial-state input
        if backend == "mamba":
            return mamba_selective_scan(u, delta, a, b, c)
        if backend == "fused":
            return selective_scan(u, delta, a, b, c, h0, chunk=self.chunk)
        if backend == "compiled":
            return compiled_selective_scan(u, delta, a, b, c, h0, eager=partial(selective_scan, chunk=self.chunk))
        log_a = delta[..., None] * a  # (B, L, d, N)
        bu = delta[..., None] * b[:, :, None, :] * u[..., None]
        scan = scan_sequential if backend == "sequential" else partial(scan_parallel, chunk=self.chunk)
        hs, h = scan(log_a, bu, h0)
        return torch.einsum("bldn,bln->bld", hs, c), h

    def step(self, x: torch.Tensor, state: SSMState) -> tuple[torch.Tensor, SSMState]:
        """One time step x (B, E) -> (y (B, E), new state), in O(1) of the sequence length."""
        x_in, z = self.in_proj(x).chunk(2, dim=-1)
        if self.d_conv > 0:
            window = torch.cat([state.conv, x_in[..., None]], dim=2)  # (B, d, K)
            x_c = (window * self.conv_weight).sum(-1) + self.conv_bias
            conv_state = window[:, :, 1:]
        else:
            x_c, conv_state = x_in, state.conv
        u = F.silu(x_c)
        delta, b, c = self._ssm_inputs(u)
        a = -torch.exp(self.A_log)
        h = torch.exp(delta[..., None] * a) * state.ssm + delta[..., None] * b[:, None, :] * u[..., None]
        y = (h * c[:, None, :]).sum(-1) + self.D * u
        return self.out_proj(y * F.silu(z)), SSMState(conv_state, h)


class RMSNorm(nn.Module):
    def __init__(self, dim: int, eps: float = 1e-5) -> None:
        super().__init__()
        self.eps = eps
        self.weight = nn.Parameter(torch.ones(dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * torch.rsqrt(x.pow(2).mean(-1, keepdim=True) + self.eps) * self.weight


@dataclass(frozen=True)
class SSMMemoryConfig:
    d_model: int = 64
    num_layers: int = 2
    d_state: int = 16
    expand: int = 2
    d_conv: int = 4  # 0 disables the causal conv
    backend: str = "auto"  # "fused", "compiled" (torch.compile'd blocks: faster CPU training), "sequential", "parallel", "mamba" (CUDA kernel) or "auto" (fused on CPU, compiled in a long CPU training run where a C++ compiler is found, mamba on CUDA where it imports, else parallel)
    dt_min: float = 1e-3  # Δ is initialized log-uniform in [dt_min, dt_max] (Mamba's defaults)
    dt_max: float = 1e-1
    # The belief the planner attends to: False = the last step's output only (M = 1); True = that
    # output plus the last block's state h_L read as d_state tokens (M = 1 + d_state). The output is
    # a d_model projection of a d_inner x d_state state; the state tokens hand the planner the whole
    # belief of eq. 5 (the paper probes "the final hidden state"), still O(1) in the context length.
    state_tokens: bool = False
    # Odometry (as in TransformerMemoryConfig): one displacement per discrete action. Set, every
    # step's input also carries its position dead-reckoned from where the sequence began, so the
    # state can file what it sees by where; the state carries the position on (`SSMMemoryState`).
    odometry: tuple[tuple[float, ...], ...] = ()
    # True: the planner attends to every step's output, one token per step as with the Transformer
    # memory (not with state_tokens); the memory then runs over the whole window at each plan (no
    # O(1) `step`). For comparing memories under one per-step planner mask (SMNIST).
    step_tokens: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "odometry", odometry_rows(self.odometry))
        if self.step_tokens and self.state_tokens:
            raise InvalidModelConfig(
                "step_tokens gives the planner every step's output; it does not combine with state_tokens "
                "(tokens of the last state). Set one of them."
            )


class SSMMemoryState(NamedTuple):
    """What `step` continues from: each block's state and where the last step was (odometry)."""

    blocks: list[SSMState]
    position: torch.Tensor  # (B, P): the last step's dead-reckoned position; P = 0 without odometry


class SSMMemory(RecurrentMemory):
    """A stack of pre-norm residual selective-SSM blocks; its tokens are the output at the last step
    (M = 1), with `state_tokens` also the last block's state as d_state tokens, and with
    `step_tokens` every step's output instead."""

    def __init__(self, obs_dim: int, action: ActionSpec, config: SSMMemoryConfig = SSMMemoryConfig()) -> None:
        super().__init__()
        self.config = config
        self.d_model = config.d_model
        self.embed = ObsActionEmbedding(obs_dim, action, config.d_model)
        self.norms = nn.ModuleList(RMSNorm(config.d_model) for _ in range(config.num_layers))
        self.mixers = nn.ModuleList(
            SelectiveSSM(
                config.d_model,
                d_state=config.d_state,
                expand=config.expand,
                d_conv=config.d_conv,
                backend=config.backend,
                dt_min=config.dt_min,
                dt_max=config.dt_max,
            )
            for _ in range(config.num_layers)
        )
        self.norm_out = RMSNorm(config.d_model)
        if config.state_tokens:
            d_inner = config.expand * config.d_model
            self.state_proj = nn.Sequential(nn.Linear(d_inner, config.d_model), RMSNorm(config.d_model))
        displacement = check_odometry(config.odometry, action) if config.odometry else torch.zeros(0, 0)
        self.register_buffer("displacement", displacement, persistent=False)

    def _tokens(self, out: torch.Tensor, state: SSMMemoryState) -> MemoryTokens:
        """The belief tokens from the last output (B, 1, E) and the blocks' states."""
        if self.config.state_tokens:
            # (B, d_inner, d_state) -> d_state tokens of width d_inner -> E
            out = torch.cat([out, self.state_proj(state.blocks[-1].ssm.transpose(1, 2))], dim=1)
        return MemoryTokens(out, torch.ones(out.shape[:2], dtype=torch.bool, device=out.device))

    def prefill(
        self, obs: torch.Tensor, prev_actions: torch.Tensor, mask: torch.Tensor
    ) -> tuple[MemoryTokens, SSMMemoryState]:
        self.check_can_step()
        out, state = self.sequence(obs, prev_actions, mask)
        return self._tokens(out[:, -1:], state), state

    def initial_state(self, batch_size: int, device: torch.device | str) -> SSMMemoryState:
        position = torch.zeros(batch_size, self.displacement.shape[1], device=device)
        return SSMMemoryState([m.initial_state(batch_size, device) for m in self.mixers], position)

    def _embed(
        self, obs: torch.Tensor, prev_actions: torch.Tensor, valid_prev: torch.Tensor, start: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The per-step inputs (B, L, E) and, with odometry, each step's position (B, L, P)."""
        x = self.embed(obs, prev_actions, valid_prev)
        if not self.config.odometry:
            return x, None
        pos = position_from_start(prev_actions, valid_prev, self.displacement, start)
        return x + position_embedding(pos, self.d_model), pos

    def sequence(
        self, obs: torch.Tensor, prev_actions: torch.Tensor, mask: torch.Tensor, state: SSMMemoryState | None = None
    ) -> tuple[torch.Tensor, SSMMemoryState]:
        state = state if state is not None else self.initial_state(obs.shape[0], obs.device)
        x, pos = self._embed(obs, prev_actions, prev_action_valid(mask), state.position)
        new_blocks = []
        for norm, mixer, s in zip(self.norms, self.mixers, state.blocks):
            y, s = mixer(norm(x), mask, s)
            x = x + y
            new_blocks.append(s)
        position = state.position if pos is None else pos[:, -1]
        return self.norm_out(x), SSMMemoryState(new_blocks, position)

    def forward(self, obs: torch.Tensor, prev_actions: torch.Tensor, mask: torch.Tensor) -> MemoryTokens:
        if self.tokens_per_step:
            return step_tokens(self.sequence(obs, prev_actions, mask)[0], mask)
        return self.prefill(obs, prev_actions, mask)[0]

    def step(
        self, obs_t: torch.Tensor, prev_action_t: torch.Tensor | None, state: SSMMemoryState
    ) -> tuple[MemoryTokens, SSMMemoryState]:
        self.check_can_step()
        b = obs_t.shape[0]
        prev, valid = step_prev_action(self.embed.act.action, prev_action_t, b, obs_t.device)
        x, pos = self._embed(obs_t[:, None], prev[:, None], valid[:, None], state.position)
        x = x[:, 0]
        new_blocks = []
        for norm, mixer, s in zip(self.norms, self.mixers, state.blocks):
            y, s = mixer.step(norm(x), s)
            x = x + y
            new_blocks.append(s)
        out = self.norm_out(x)[:, None]
        new = SSMMemoryState(new_blocks, state.position if pos is None else pos[:, 0])
        return self._tokens(out, new), new
