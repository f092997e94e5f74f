"""A thin `torch.utils.data` adapter over the WindowSampler: an IterableDataset of whole batches.

The sampler already draws a batch with one vectorized gather, so the DataLoader does no batching
(`batch_size=None`); it only moves sampling to worker processes when `num_workers > 0`, each worker
with its own seed (SeedSequence([seed, worker id])). With `num_workers=0` the stream is the
sampler's own, which a training run can checkpoint and resume exactly (`state` / `set_state`).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any, TypedDict

import numpy as np
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

from pomdiffuser.batch import TorchBatch, to_torch
from pomdp_plan_bench.data.sampler import EpisodeArrays, WindowSampler
from pomdp_plan_bench.data.windows import WindowBatch


class _WindowSettings(TypedDict):
    """The WindowSampler arguments every sampler of one dataset shares (all but the seed)."""

    context_length: int
    plan_horizon: int
    goal: str
    min_context: int
    stop_at_goal: bool
    plan_starts: str


class WindowDataset(IterableDataset):
    """An endless stream of `WindowBatch`es of `batch_size` windows (L context steps, H plan steps)."""

    def __init__(
        self,
        arrays: EpisodeArrays,
        context_length: int,
        plan_horizon: int,
        batch_size: int,
        seed: int,
        goal: str = "dataset",
        min_context: int = 1,
        stop_at_goal: bool = False,
        plan_starts: str = "any",
    ) -> None:
        super().__init__()
        self.arrays, self.batch_size, self.seed = arrays, batch_size, seed
        self.kwargs = _WindowSettings(
            context_length=context_length,
            plan_horizon=plan_horizon,
            goal=goal,
            min_context=min_context,
            stop_at_goal=stop_at_goal,
            plan_starts=plan_starts,
        )
        # The in-process sampler (num_workers=0); built now so that a bad window setting fails here.
        self.sampler = WindowSampler(arrays, seed=seed, **self.kwargs)

    def __iter__(self) -> Iterator[WindowBatch]:
        info = get_worker_info()
        sampler = self.sampler
        if info is not None:  # one independent stream per worker process
            seed = np.random.SeedSequence([self.seed, info.id])
            sampler = WindowSampler(self.arrays, seed=seed, **self.kwargs)
        while True:
            yield sampler.sample(self.batch_size)

    def state(self) -> Mapping[str, Any]:
        """The in-process sampler's RNG state (for checkpoints)."""
        return self.sampler.rng.bit_generator.state

    def set_state(self, state: Mapping[str, Any]) -> None:
        self.sampler.rng.bit_generator.state = state


def _identity(batch: WindowBatch) -> WindowBatch:
    return batch


def _host_tensors(batch: WindowBatch) -> TorchBatch:
    return to_torch(batch, "cpu")


def window_loader(dataset: WindowDataset, num_workers: int = 0, pin_memory: bool = False) -> DataLoader:
    """A DataLoader over whole batches (no collation; `pomdiffuser.to_torch` moves them to a device).

    pin_memory: yield `TorchBatch`es on the CPU in page-locked memory instead, for fast
    non-blocking copies to a GPU (`batch.to(device, non_blocking=True)`).
    """
    return DataLoader(
        dataset,
        batch_size=None,
        collate_fn=_host_tensors if pin_memory else _identity,
        num_workers=num_workers,
        pin_memory=pin_memory,
        persistent_workers=num_workers > 0,
        prefetch_factor=4 if num_workers > 0 else None,
    )


def infinite(loader: DataLoader) -> Iterator[WindowBatch]:
    """Iterate a loader forever (the dataset is endless; this guards against a finite one)."""
    while True:
        yield from loader


__all__ = ["WindowDataset", "infinite", "window_loader"]
