"""How a training run is executed, not what it trains: the `[run]` table of a config file.

    [run]
    device = "cpu"          # "auto": cuda if available, else cpu
    torch_threads = 1       # one core, leaving the other to the rest of a shared machine
    checkpoint_every = 250

These options say where and how a run goes (device, threads, budget, logging, numerics), not
what it trains: the data, model, objective and schedule are the experiment tables'. So the
checkpoint's experiment config leaves them out, and a run folder's config.json keeps them beside
it as a record of how that run went. Some change the numbers a run ends with without changing
what it trains (`precision`, `compile`, and `micro_batches`, whose window streams draw from seeds
of their own).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from pomdp_plan_bench.errors import InvalidTrainConfig

DEVICES: tuple[str, ...] = ("auto", "cpu", "cuda", "mps")
PRECISIONS: tuple[str, ...] = ("auto", "fp32", "bf16")
ARRAYS: tuple[str, ...] = ("auto", "memory", "mmap")
MAX_COUNT = 10**9  # a count above this is a typo, not a run


@dataclass(frozen=True)
class RunOptions:
    """Device, parallelism, budget, logging and data handling of one training run."""

    device: str = "auto"  # "auto": cuda if available, else cpu
    # > 0: torch.set_num_threads; 0: torch's default, the cores this process may use (its CPU
    # affinity, or OMP_NUM_THREADS, which torchrun sets to 1 when it starts several ranks)
    torch_threads: int = 0
    num_workers: int = 0  # DataLoader workers; 0 samples in the training process (exact resume)
    max_minutes: float = 0.0  # > 0: stop (and checkpoint) after this many minutes of training (not data loading)
    log_every: int = 50
    checkpoint_every: int = 1000
    tensorboard: bool = False  # also log to TensorBoard (if the package is installed)
    out_dir: str = ""  # default runs/NAME
    # the global batch ([train] batch_size) is split over ranks x micro_batches window streams; a
    # rank accumulates its micro-batches' gradients, so one process with micro_batches = N
    # computes the step N ranks compute
    micro_batches: int = 1
    precision: str = "auto"  # "auto": bf16 autocast (and TF32 matmuls) on CUDA, fp32 elsewhere; "fp32"; "bf16"
    compile: bool = False  # torch.compile the training loss (the first steps compile)
    dist_timeout_minutes: float = 10.0  # a collective waiting longer (a dead or stuck rank) fails the run
    build: bool = False  # build a missing (non-mini) dataset instead of failing; -mini cards always build
    # where the flat training arrays live: "memory" (read into each process), "mmap" (a cached
    # flat copy, memory-mapped, so the ranks of one machine share one page cache), "auto" (mmap
    # when several ranks train, else memory)
    arrays: str = "auto"

    def __post_init__(self) -> None:
        for name in ("log_every", "checkpoint_every", "micro_batches"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= MAX_COUNT:
                _bad(name, value, f"a positive integer up to {MAX_COUNT:,}")
        if self.precision not in PRECISIONS:
            _bad("precision", self.precision, f"one of {PRECISIONS}")
        if self.arrays not in ARRAYS:
            _bad("arrays", self.arrays, f"one of {ARRAYS}")
        if self.dist_timeout_minutes <= 0:
            _bad("dist_timeout_minutes", self.dist_timeout_minutes, "a positive number of minutes")
        if self.num_workers < 0 or self.max_minutes < 0 or self.torch_threads < 0:
            _bad(
                "num_workers/max_minutes/torch_threads",
                (self.num_workers, self.max_minutes, self.torch_threads),
                "non-negative values",
            )
        if self.device not in DEVICES and not self.device.startswith("cuda:"):
            _bad("device", self.device, f"one of {DEVICES} or 'cuda:N'")

    def out_dir_for(self, name: str) -> Path:
        """The run folder of the experiment `name`: `out_dir`, else runs/NAME."""
        return Path(self.out_dir) if self.out_dir else Path("runs") / name


def _bad(key: str, value: Any, expected: str) -> NoReturn:
    raise InvalidTrainConfig(f"[run] {key} = {value!r} is invalid: expected {expected}.")
