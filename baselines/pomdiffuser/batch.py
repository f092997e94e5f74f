"""WindowBatch (numpy) -> torch tensors on a device, and the memory input sequence built from it."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch

from pomdp_plan_bench.data.windows import WindowBatch
from pomdp_plan_bench.errors import InvalidBatch


@dataclass(frozen=True)
class TorchBatch:
    """The torch twin of `WindowBatch` (same fields, same shapes, tensors on one device)."""

    context_obs: torch.Tensor  # (B, L, D) float32
    context_actions: torch.Tensor  # (B, L) int64 or (B, L, A) float32
    plan_obs: torch.Tensor  # (B, H, D) float32; plan_obs[:, 0] is the current observation
    plan_actions: torch.Tensor  # (B, H) int64 or (B, H, A) float32
    goal: torch.Tensor  # (B, G) float32
    mask: torch.Tensor  # (B, L) bool, left padding
    plan_mask: torch.Tensor | None = None  # (B, H) bool: False where a plan action is undefined; None = all real

    def __len__(self) -> int:
        return int(self.context_obs.shape[0])

    def __getitem__(self, rows: slice | torch.Tensor) -> TorchBatch:
        """The windows `rows` (a slice or an index tensor) of every field."""
        return TorchBatch(
            **{f.name: None if getattr(self, f.name) is None else getattr(self, f.name)[rows] for f in fields(self)}
        )

    def to(self, device: torch.device | str, non_blocking: bool = False) -> TorchBatch:
        """Every field on `device` (`non_blocking` overlaps the copy from pinned memory with compute)."""
        return TorchBatch(
            **{
                f.name: None
                if getattr(self, f.name) is None
                else getattr(self, f.name).to(device, non_blocking=non_blocking)
                for f in fields(self)
            }
        )

    def pin_memory(self) -> TorchBatch:
        """A copy in page-locked host memory (the DataLoader calls this with `pin_memory=True`)."""
        return TorchBatch(
            **{
                f.name: None if getattr(self, f.name) is None else getattr(self, f.name).pin_memory()
                for f in fields(self)
            }
        )


def check_left_padded(mask: np.ndarray | torch.Tensor) -> None:
    """Raise InvalidBatch unless every row of `mask` is False...False then True...True."""
    m = torch.as_tensor(mask)
    if m.dim() != 2 or m.dtype != torch.bool:
        raise InvalidBatch(f"mask must be a (B, L) bool array, got shape {tuple(m.shape)} dtype {m.dtype}.")
    if m.shape[1] > 1 and bool((m[:, :-1] & ~m[:, 1:]).any()):
        bad = int((m[:, :-1] & ~m[:, 1:]).any(dim=1).nonzero()[0, 0])
        raise InvalidBatch(
            f"mask row {bad} is not left-padded (a True is followed by a False). "
            "Windows must pad on the left only: mask = [False]*pad + [True]*n."
        )


def to_torch(batch: WindowBatch, device: torch.device | str = "cpu") -> TorchBatch:
    """Convert a numpy `WindowBatch` to a `TorchBatch` on `device` (actions keep int64 / float32)."""
    check_left_padded(batch.mask)
    b = len(batch)
    for name in ("context_actions", "plan_obs", "plan_actions", "goal", "mask", "plan_mask"):
        if getattr(batch, name, None) is None:
            continue
        n = getattr(batch, name).shape[0]
        if n != b:
            raise InvalidBatch(f"{name} has batch size {n} but context_obs has {b}; all fields need the same B.")

    def conv(x: np.ndarray | None) -> torch.Tensor | None:
        if x is None:
            return None
        x = np.asarray(x)
        if x.dtype == np.bool_:
            return torch.from_numpy(x).to(device)
        if np.issubdtype(x.dtype, np.integer):
            return torch.from_numpy(x.astype(np.int64)).to(device)
        return torch.from_numpy(x.astype(np.float32)).to(device)

    return TorchBatch(**{f.name: conv(getattr(batch, f.name, None)) for f in fields(TorchBatch)})


@dataclass(frozen=True)
class MemoryInputs:
    """What a memory encoder reads: (o_t, a_{t-1}) pairs, the current observation appended last.

    The current observation plan_obs[:, 0] is paired with the last context action, so the final
    belief h_t (eq. 5) already contains o_t. Whether a_{t-1} exists is `mask` shifted right by one
    (the first real step has no previous action), so encoders derive it from `mask`.
    """

    obs: torch.Tensor  # (B, L+1, D)
    prev_actions: torch.Tensor  # (B, L+1) int64 or (B, L+1, A) float32; junk where no a_{t-1}
    mask: torch.Tensor  # (B, L+1) bool, left padding; the last step is always True


def memory_inputs(
    context_obs: torch.Tensor,  # (B, L, D)
    context_actions: torch.Tensor,  # (B, L) or (B, L, A)
    mask: torch.Tensor,  # (B, L)
    current_obs: torch.Tensor,  # (B, D)
) -> MemoryInputs:
    """Build the memory sequence [(o_1, -), (o_2, a_1), ..., (o_L, a_{L-1}), (o_t, a_L)]."""
    b = context_obs.shape[0]
    first = torch.zeros_like(context_actions[:, :1])
    return MemoryInputs(
        obs=torch.cat([context_obs, current_obs[:, None]], dim=1),
        prev_actions=torch.cat([first, context_actions], dim=1),
        mask=torch.cat([mask, torch.ones(b, 1, dtype=torch.bool, device=mask.device)], dim=1),
    )


def batch_memory_inputs(batch: TorchBatch) -> MemoryInputs:
    """`memory_inputs` of a training batch (the current observation is plan_obs[:, 0])."""
    return memory_inputs(batch.context_obs, batch.context_actions, batch.mask, batch.plan_obs[:, 0])


def prev_action_valid(mask: torch.Tensor) -> torch.Tensor:
    """(B, L) bool: True where step t has a previous action a_{t-1} (mask shifted right by one)."""
    return torch.cat([torch.zeros_like(mask[:, :1]), mask[:, :-1]], dim=1)
