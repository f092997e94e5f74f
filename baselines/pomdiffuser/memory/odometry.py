"""Odometry: where each step of a context was, dead-reckoned from its discrete actions.

A memory given positions can index what it saw by where it saw it, instead of learning to integrate
the action sequence. `displacement` holds one row per discrete action (the maze's
[[-1, 0], [1, 0], [0, -1], [0, 1]]: up, down, left, right in (row, col)). A move into a step only
counts where its action is valid (not the first step, not padding), so left padding moves nothing.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch

from pomdiffuser.layers import ActionSpec, sinusoidal_embedding
from pomdp_plan_bench.errors import InvalidModelConfig

Rows = tuple[tuple[float, ...], ...]


def odometry_rows(rows: Iterable[Iterable[float]]) -> Rows:
    """The config value as a tuple of float rows of one length (a config's `__post_init__` calls it)."""
    out = tuple(tuple(float(v) for v in row) for row in rows)
    if len({len(row) for row in out}) > 1:
        raise InvalidModelConfig(f"odometry rows must all have the same length, got {out}.")
    return out


def check_odometry(rows: Rows, action: ActionSpec) -> torch.Tensor:
    """The (A, P) displacement table, refused unless there is one row per discrete action."""
    if not action.discrete or len(rows) != action.n:
        raise InvalidModelConfig(
            f"odometry needs one displacement per discrete action ({action.n}), "
            f"got {len(rows)} rows for a {'discrete' if action.discrete else 'Box'} action."
        )
    return torch.tensor(rows, dtype=torch.float32)


def moves(prev_actions: torch.Tensor, valid_prev: torch.Tensor, displacement: torch.Tensor) -> torch.Tensor:
    """(B, L) actions a_{t-1} into each step, (B, L) their validity -> (B, L, P) the move into step t."""
    return displacement[prev_actions] * valid_prev[..., None].to(displacement.dtype)


def dead_reckoning(prev_actions: torch.Tensor, valid_prev: torch.Tensor, displacement: torch.Tensor) -> torch.Tensor:
    """(B, L, P) the position of each step relative to the last one (which is at 0)."""
    m = moves(prev_actions, valid_prev, displacement)
    after = m.flip(1).cumsum(1).flip(1) - m  # sum of the moves into steps t+1..L-1
    return -after


def position_from_start(
    prev_actions: torch.Tensor, valid_prev: torch.Tensor, displacement: torch.Tensor, start: torch.Tensor | None = None
) -> torch.Tensor:
    """(B, L, P) the position of each step relative to where the sequence began (or to `start` (B, P)).

    Causal, unlike `dead_reckoning`: step t's position depends on steps <= t only, so a recurrent
    memory can carry it in its state.
    """
    pos = moves(prev_actions, valid_prev, displacement).cumsum(1)
    return pos if start is None else pos + start[:, None]


def position_embedding(pos: torch.Tensor, d_model: int) -> torch.Tensor:
    """(B, L, P) positions -> (B, L, d_model) sinusoids, d_model // P features per axis (zero-padded)."""
    axes = pos.shape[-1]
    width = d_model // axes
    emb = torch.cat([sinusoidal_embedding(pos[..., i], width, max_period=64.0) for i in range(axes)], dim=-1)
    return torch.nn.functional.pad(emb, (0, d_model - emb.shape[-1]))
