"""Data-parallel training with torch.distributed (DDP): the ranks, the process group, the launcher.

A run of N ranks is N copies of `train` started by torchrun, which sets RANK, WORLD_SIZE,
LOCAL_RANK and the rendezvous address in each one's environment:

    torchrun --standalone --nproc-per-node 2 -m pomdiffuser.train CONFIG     # one machine
    pomdp-bench train CONFIG --nproc 2                                       # the same, launched for you

Several machines join through torchrun's c10d rendezvous (the same command on every node):

    torchrun --nnodes 2 --nproc-per-node 8 --rdzv-backend c10d --rdzv-endpoint HOST:29500 \\
        --rdzv-id RUN -m pomdiffuser.train CONFIG

The backend is NCCL on CUDA and gloo on CPU. torchrun ends every rank when one fails, and a
collective that waits longer than `[run] dist_timeout_minutes` fails too, so a dead rank makes
the run exit with an error instead of hanging.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path

import torch
import torch.distributed as dist

from pomdp_plan_bench.errors import DistributedTrainingError, InvalidTrainConfig

TRAIN_MODULE = "pomdiffuser.train"


@dataclass(frozen=True)
class Ranks:
    """Where this process stands in a run: its rank among all, and among those of its machine."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    local_world_size: int = 1

    @property
    def is_main(self) -> bool:
        """Rank 0 alone writes logs and checkpoints."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @classmethod
    def from_env(cls) -> Ranks:
        """The ranks torchrun sets (RANK, WORLD_SIZE, LOCAL_RANK, LOCAL_WORLD_SIZE); one process without them."""
        try:
            world = int(os.environ.get("WORLD_SIZE", "1"))
            rank = int(os.environ.get("RANK", "0"))
            local = int(os.environ.get("LOCAL_RANK", "0"))
            local_world = int(os.environ.get("LOCAL_WORLD_SIZE", str(world)))
        except ValueError as e:
            raise DistributedTrainingError(
                f"bad torchrun environment ({e}); launch with torchrun or `pomdp-bench train --nproc N`."
            ) from None
        if not 0 <= rank < world:
            raise DistributedTrainingError(f"RANK={rank} is outside WORLD_SIZE={world}; launch with torchrun.")
        return cls(rank, world, local, local_world)


def resolve_device(name: str) -> torch.device:
    """'auto' -> cuda if available, else cpu."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def rank_device(name: str, ranks: Ranks) -> torch.device:
    """The device a rank trains on: 'auto' -> cuda if available, else cpu; a rank's GPU is cuda:LOCAL_RANK."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    device = torch.device(name)
    if device.type == "cuda" and ranks.distributed and device.index is None:
        if ranks.local_rank >= torch.cuda.device_count():
            raise DistributedTrainingError(
                f"local rank {ranks.local_rank} has no GPU: this machine has {torch.cuda.device_count()}; "
                "start at most that many ranks per node (--nproc-per-node)."
            )
        device = torch.device("cuda", ranks.local_rank)
    if device.type == "cuda" and device.index is not None:  # NCCL and the CUDA generators use the current device
        torch.cuda.set_device(device)
    return device


def start_process_group(ranks: Ranks, device: torch.device, timeout_minutes: float) -> bool:
    """Join the run's process group (NCCL on CUDA, gloo on CPU); True if this call created it."""
    if not ranks.distributed or dist.is_initialized():
        return False
    backend = "nccl" if device.type == "cuda" else "gloo"
    kwargs = {"device_id": device} if backend == "nccl" else {}
    dist.init_process_group(backend, timeout=timedelta(minutes=timeout_minutes), **kwargs)
    return True


_OPTIONS = {
    ("run", "out_dir"): "--out",
    ("train", "steps"): "--steps",
    ("run", "max_minutes"): "--minutes",
    ("run", "device"): "--device",
    ("train", "seed"): "--seed",
    ("run", "micro_batches"): "--micro-batches",
    ("run", "precision"): "--precision",
}


def rank_options(tables: dict[str, dict], sets: Sequence[str] = ()) -> list[str]:
    """`python -m pomdiffuser.train` options for [train] and [run] overrides by table (the inverse of
    `pomdiffuser.train.overrides`) and the command line's `--set` assignments."""
    args: list[str] = [arg for item in sets for arg in ("--set", item)]
    for table, values in tables.items():
        for key, value in values.items():
            if (table, key) == ("run", "compile"):
                args.append("--compile" if value else "--no-compile")
            elif (table, key) in _OPTIONS:
                args += [_OPTIONS[table, key], str(value)]
            else:
                raise InvalidTrainConfig(
                    f"[{table}] {key} has no `python -m {TRAIN_MODULE}` option; set it with --set {table}.{key}=VALUE."
                )
    return args


def torchrun_command(
    config: str | Path, nproc: int, args: Sequence[str] = (), entry: Sequence[str] = ("-m", TRAIN_MODULE)
) -> list[str]:
    """The torchrun command line that trains `config` on `nproc` ranks of this machine."""
    if nproc < 1:
        raise InvalidTrainConfig(f"--nproc {nproc} is invalid: expected a positive number of ranks.")
    return [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        f"--nproc-per-node={nproc}",
        "--max-restarts=0",
        *entry,
        str(config),
        *args,
    ]


def launch(
    config: str | Path,
    nproc: int,
    args: Sequence[str] = (),
    timeout_s: float | None = None,
    entry: Sequence[str] = ("-m", TRAIN_MODULE),
) -> None:
    """Train `config` on `nproc` local ranks under torchrun; raise DistributedTrainingError if any rank fails.

    args: the `pomdiffuser.train` options (e.g. ["--steps", "100"]). The ranks' output goes to this
    process's stdout/stderr. `timeout_s` bounds the whole run (tests).
    """
    cmd = torchrun_command(config, nproc, args, entry)
    try:
        code = subprocess.run(cmd, timeout=timeout_s).returncode
    except subprocess.TimeoutExpired:
        raise DistributedTrainingError(
            f"the {nproc}-rank run of {config} outlasted {timeout_s:.0f} s and was stopped."
        ) from None
    if code != 0:
        raise DistributedTrainingError(
            f"the {nproc}-rank run of {config} failed (torchrun exit code {code}); the failing rank's error is "
            "printed above. Run it again to resume from its last checkpoint, with the same --nproc."
        )


__all__ = [
    "TRAIN_MODULE",
    "Ranks",
    "launch",
    "rank_device",
    "rank_options",
    "resolve_device",
    "start_process_group",
    "torchrun_command",
]
