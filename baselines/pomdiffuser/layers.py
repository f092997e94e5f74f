"""Small building blocks shared by the models: action specs, embeddings, masked pooling."""

from __future__ import annotations

import gc
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Generic, ParamSpec, TypeVar

import torch
from torch import nn

from pomdp_plan_bench.errors import InvalidModelConfig

_P = ParamSpec("_P")
_R = TypeVar("_R")


@dataclass(frozen=True)
class ActionSpec:
    """An action space as the models see it: `n` discrete actions (int64) or a `n`-dim Box (float32)."""

    discrete: bool
    n: int

    def __post_init__(self) -> None:
        if self.n < 1:
            raise InvalidModelConfig(f"ActionSpec.n must be >= 1, got {self.n}.")

    @classmethod
    def from_space(cls, space) -> ActionSpec:
        """From a gymnasium Discrete or Box space."""
        import gymnasium

        if isinstance(space, gymnasium.spaces.Discrete):
            return cls(discrete=True, n=int(space.n))
        if isinstance(space, gymnasium.spaces.Box):
            return cls(discrete=False, n=int(math.prod(space.shape)))
        raise InvalidModelConfig(f"unsupported action space {space!r}; expected Discrete or Box.")


def sinusoidal_embedding(positions: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """(...,) positions (int or float) -> (..., dim) sin/cos features (Vaswani et al.)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=positions.device) / max(half, 1))
    args = positions.float()[..., None] * freqs
    emb = torch.cat([torch.sin(args), torch.cos(args)], dim=-1)
    if dim % 2:
        emb = torch.cat([emb, torch.zeros_like(emb[..., :1])], dim=-1)
    return emb


class StepEmbedding(nn.Module):
    """Diffusion-step embedding k -> (B, dim): sinusoid then a 2-layer MLP (Ho et al.)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim
        self.mlp = nn.Sequential(nn.Linear(dim, 2 * dim), nn.Mish(), nn.Linear(2 * dim, dim))

    def forward(self, k: torch.Tensor) -> torch.Tensor:
        return self.mlp(sinusoidal_embedding(k, self.dim))


class ActionEmbedding(nn.Module):
    """Embed a_{t-1}; a learned 'no previous action' vector where `valid` is False."""

    def __init__(self, action: ActionSpec, dim: int) -> None:
        super().__init__()
        self.action = action
        self.proj = nn.Embedding(action.n, dim) if action.discrete else nn.Linear(action.n, dim)
        self.none = nn.Parameter(torch.zeros(dim))

    def forward(self, actions: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """actions (..., ) int64 or (..., A) float; valid (...,) bool -> (..., dim)."""
        if self.action.discrete:
            # padded / missing actions may hold any value: clamp so the lookup stays in range
            emb = self.proj(actions.long().clamp(0, self.action.n - 1))
        else:
            emb = self.proj(actions.float())
        return torch.where(valid[..., None], emb, self.none.expand_as(emb))


class ObsActionEmbedding(nn.Module):
    """x_t = MLP(o_t) + emb(a_{t-1}): the per-step input of every memory encoder."""

    def __init__(self, obs_dim: int, action: ActionSpec, dim: int) -> None:
        super().__init__()
        self.obs = nn.Sequential(nn.Linear(obs_dim, dim), nn.GELU(), nn.Linear(dim, dim))
        self.act = ActionEmbedding(action, dim)

    def forward(self, obs: torch.Tensor, prev_actions: torch.Tensor, prev_valid: torch.Tensor) -> torch.Tensor:
        return self.obs(obs) + self.act(prev_actions, prev_valid)


def masked_mean(x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """(B, M, E), (B, M) bool -> (B, E) mean over the True tokens."""
    if mask is None:
        return x.mean(dim=1)
    w = mask.to(x.dtype)[..., None]
    return (x * w).sum(dim=1) / w.sum(dim=1).clamp_min(1.0)


def step_prev_action(
    action: ActionSpec, prev_action: torch.Tensor | None, batch_size: int, device: torch.device | str
) -> tuple[torch.Tensor, torch.Tensor]:
    """For a single belief update: (a_{t-1}, valid) with a dummy action and valid=False when None."""
    if prev_action is not None:
        return prev_action, torch.ones(batch_size, dtype=torch.bool, device=device)
    dummy = (
        torch.zeros(batch_size, dtype=torch.long, device=device)
        if action.discrete
        else torch.zeros(batch_size, action.n, device=device)
    )
    return dummy, torch.zeros(batch_size, dtype=torch.bool, device=device)


def attention_block_mask(valid: torch.Tensor, causal: bool, num_heads: int) -> torch.Tensor:
    """(B, T) bool valid tokens -> (B * heads, T, T) bool mask for nn.Transformer* (True = may not attend).

    No query attends to an invalid key or (if causal) to a later one; every query may attend to
    itself, so no attention row is empty (an empty row gives NaN). Outputs at invalid positions are
    then junk that no valid position reads.
    """
    t = valid.shape[1]
    eye = torch.eye(t, dtype=torch.bool, device=valid.device)
    blocked = ~valid[:, None, :] & ~eye[None]
    if causal:
        blocked = blocked | torch.triu(torch.ones(t, t, dtype=torch.bool, device=valid.device), diagonal=1)[None]
    return blocked.repeat_interleave(num_heads, dim=0)


@contextmanager
def gc_paused() -> Iterator[None]:
    """Pause Python's cyclic GC: a loop that creates L tensors otherwise pays collections whose cost
    grows with the live objects (measured: 23 vs 15 us/step at L=4096, constant when paused)."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


class CompileOpaque(Generic[_P, _R]):
    """A function that an outer `torch.compile` runs as it is, without tracing into it.

    `torch.compiler.disable` would do this as a decorator, but it imports torch._dynamo (and sympy),
    seconds of import that sampling and scoring never use. This wrapper calls the function directly
    until `seal_for_compile()` (called before any `torch.compile` of a model) swaps in the disabled one.
    """

    registry: list[CompileOpaque] = []

    def __init__(self, fn: Callable[_P, _R]) -> None:
        self.fn = fn
        self.target: Callable[_P, _R] = fn
        self.__doc__ = fn.__doc__
        self.__name__ = fn.__name__
        self.__wrapped__ = fn
        CompileOpaque.registry.append(self)

    def __call__(self, *args: _P.args, **kwargs: _P.kwargs) -> _R:
        return self.target(*args, **kwargs)

    def seal(self) -> None:
        if self.target is self.fn:
            self.target = torch.compiler.disable(self.fn)


def compile_opaque(fn: Callable[_P, _R]) -> CompileOpaque[_P, _R]:
    """Decorator: `fn` stays opaque to an outer `torch.compile` once `seal_for_compile()` has run."""
    return CompileOpaque(fn)


def seal_for_compile() -> None:
    """Make every `compile_opaque` function opaque to torch.compile; call before compiling a model."""
    for opaque in CompileOpaque.registry:
        opaque.seal()
