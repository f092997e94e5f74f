"""Training speed of the maze CPU configs: gradient steps/s and windows/s, variants side by side in one run.

    python benchmarks/train_speed.py                                   # every 9x9 CPU config
    python benchmarks/train_speed.py --configs ssm tf-odometry --variants base batch128 compile --steps 30
    python benchmarks/train_speed.py --configs longhorizon-ssm longhorizon-latent-ssm --variants base width2x

For each config (baselines/configs/memorymaze2d-9x9-NAME-cpu.toml) and each variant, it builds the
model on the config's mini card (the same windows, shapes and model as the full card; only the data
is smaller), runs `--warmup` untimed gradient steps, then times `--steps` steps of sampling + forward
+ backward + AdamW, exactly what `pomdp-bench train` does per step. Variants:

* base: the config as `pomdp-bench train` runs it (its batch size, its torch_threads: torch's
  default, every core this process may use, where the config leaves it 0 as the CPU configs do; an SSM
  "auto" scan resolved as the training loop does: "compiled" on this CPU where a C++ compiler is
  found, the config's steps being enough to pay for the compile);
* scan-fused: the SSM configs with `backend = "fused"` (the eager scan, what "auto" trained with
  before it chose the compiled one);
* batch128: batch 128 (more windows per step: the per-step overhead is paid once per 128 windows);
* compile: `torch.compile` of the model's loss (inductor on CPU; the first steps compile);
* threads1: one torch thread (`--set run.torch_threads=1`, for a machine that other jobs share:
  on cores another job uses, one thread can be the faster);
* scan-compiled: the SSM configs with `backend = "compiled"` (the scan in torch.compile'd blocks
  of steps; the first steps compile, then are timed);
* width2x: every width (`d_model` of the memory, the planner, the inverse dynamics and a
  homogeneous model) doubled: how a model's cost grows with its size (section 5.5);
* denormals: float32 denormals left on (every variant else flushes them, as `pomdp-bench train`
  does on CPU: an SSM's fast-decaying modes drive its state into denormals, which x86 multiplies
  tens of times slower).

Each row also gives the step's FLOPs (the matmuls, convolutions and attention that
`torch.utils.flop_counter` counts in one forward + backward; the elementwise scan counts none) and
its FLOP utilization: the FLOPs/s of the timed steps against a `torch.mm` of two 1024x1024 float32
matrices timed just before, in the same process with the same threads.

The variants of a config are built and warmed up first (compiles included), then timed in
`--rounds` alternating rounds of `--steps` steps each, so that a machine's changing load reaches all
of them alike; a row gives the median round. Figures, not assertions. The ratio column compares
each variant with `base` of the same config, measured side by side in the same process.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch

from pomdiffuser.batch import to_torch
from pomdiffuser.layers import seal_for_compile
from pomdiffuser.memory.ssm import SelectiveSSM, prefer_compiled_scan
from pomdiffuser.torch_data import WindowDataset
from pomdiffuser.training.config import read_config
from pomdiffuser.training.data import load_training_data
from pomdiffuser.training.loop import model_for_data

CONFIGS = Path(__file__).resolve().parents[1] / "baselines" / "configs"
NAMES = (
    "null",
    "ssm",
    "rnn",
    "tf-odometry",
    "homogeneous",
    "longhorizon-ssm",
    "longhorizon-latent-ssm",
)
VARIANTS = (
    "base",
    "scan-fused",
    "batch128",
    "compile",
    "scan-compiled",
    "threads1",
    "width2x",
    "denormals",
)
DEFAULT_THREADS = torch.get_num_threads()  # torch's default, read before any variant sets its own
WIDTH_TABLES = ("memory_args", "planner_args", "inverse_dynamics", "args")  # the model tables with a d_model


@dataclasses.dataclass
class Runner:
    """One variant of one config, built and warmed up: `one_step` runs a training step."""

    config: str
    variant: str
    batch: int
    threads: int
    flush_denormal: bool
    flops_per_step: float  # counted matmul / conv / attention FLOPs of one forward + backward
    one_step: Callable[[], None]
    rounds: list[tuple[float, float]] = dataclasses.field(default_factory=list)  # (steps/s, mm FLOP/s)

    def time(self, steps: int) -> None:
        """One round: the matmul rate, then `steps` timed steps, with this variant's threads."""
        torch.set_num_threads(self.threads)
        torch.set_flush_denormal(self.flush_denormal)
        mm = matmul_rate()
        start = time.perf_counter()
        for _ in range(steps):
            self.one_step()
        self.rounds.append((steps / (time.perf_counter() - start), mm))

    @property
    def steps_per_s(self) -> float:
        return statistics.median(r[0] for r in self.rounds)

    @property
    def windows_per_s(self) -> float:
        return self.steps_per_s * self.batch

    @property
    def mm_flops_per_s(self) -> float:
        return statistics.median(r[1] for r in self.rounds)

    @property
    def utilization(self) -> float:
        """The counted FLOPs/s of a step as a share of the matmul rate of the same round (median)."""
        return statistics.median(self.flops_per_step * sps / mm for sps, mm in self.rounds)


def matmul_rate(n: int = 1024, repeats: int = 8) -> float:
    """FLOPs/s of torch.mm on two (n, n) float32 matrices at the current thread count (best of `repeats`)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    torch.mm(a, b)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        torch.mm(a, b)
        best = min(best, time.perf_counter() - start)
    return 2 * n**3 / best


def doubled(table: dict | None) -> dict | None:
    """A model table with its d_model doubled (None and tables without one unchanged)."""
    if not table or "d_model" not in table:
        return table
    return {**table, "d_model": 2 * table["d_model"]}


def prepare(name: str, variant: str, warmup: int) -> Runner:
    config = read_config(CONFIGS / f"memorymaze2d-9x9-{name}-cpu.toml")
    cfg = config.experiment
    data_cfg = dataclasses.replace(cfg.data, dataset=f"{cfg.data.dataset}-mini")
    batch = 128 if variant == "batch128" else cfg.train.batch_size
    threads = 1 if variant == "threads1" else config.run.torch_threads or DEFAULT_THREADS
    torch.set_num_threads(threads)
    torch.set_flush_denormal(variant != "denormals")
    torch.manual_seed(0)
    data = load_training_data(data_cfg)
    sampler = WindowDataset(
        data.arrays,
        data_cfg.context_length,
        data_cfg.horizon,
        batch,
        seed=0,
        goal=data_cfg.goal,
        min_context=data_cfg.min_context,
        stop_at_goal=data_cfg.stop_at_goal,
        plan_starts=data_cfg.plan_starts,
    ).sampler
    model_cfg = cfg.model
    if variant.startswith("scan-"):
        scan = "compiled" if variant.startswith("scan-compiled") else "fused"
        model_cfg = dataclasses.replace(model_cfg, memory_args={**model_cfg.memory_args, "backend": scan})
    if variant == "width2x":
        model_cfg = dataclasses.replace(model_cfg, **{t: doubled(getattr(model_cfg, t)) for t in WIDTH_TABLES})
    model = model_for_data(model_cfg, data_cfg, data)
    prefer_compiled_scan(model, torch.device("cpu"), cfg.train.steps)  # what the training loop does with "auto"
    if model.latent:  # latent planning: time stage 2, the autoencoder frozen
        model.autoencoder.requires_grad_(False)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.train.lr)
    noise = torch.Generator().manual_seed(1)
    loss_fn = model.loss
    if variant == "compile":
        seal_for_compile()  # as the training loop does: the scans stay opaque to the outer compile
        loss_fn = torch.compile(model.loss, dynamic=False)

    def one_step() -> None:
        b = to_torch(sampler.sample(batch))
        loss = loss_fn(b) if variant == "compile" else sum(model.loss_terms(b, generator=noise).values())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.train.grad_clip)
        opt.step()

    model.train()
    for _ in range(warmup):
        one_step()
    from torch.utils.flop_counter import FlopCounterMode

    # counted on a copy with the eager scan: a compiled function run under the counter's dispatch mode
    # falls back to eager for good (the scan's elementwise work counts no FLOPs either way)
    counted = copy.deepcopy(model)
    for block in counted.modules():
        if isinstance(block, SelectiveSSM):
            block.backend, block.auto_training_backend = "fused", None
    with FlopCounterMode(display=False) as counter:
        b = to_torch(sampler.sample(batch))
        sum(counted.loss_terms(b, generator=torch.Generator().manual_seed(2)).values()).backward()
    del counted
    return Runner(name, variant, batch, threads, variant != "denormals", counter.get_total_flops(), one_step)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", nargs="+", default=list(NAMES), choices=NAMES)
    ap.add_argument("--variants", nargs="+", default=["base", "batch128"], choices=VARIANTS)
    ap.add_argument("--steps", type=int, default=10, help="timed steps per round")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds over the variants")
    ap.add_argument("--warmup", type=int, default=3)
    args = ap.parse_args()
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads available; {args.rounds} rounds of "
        f"{args.steps} timed steps after {args.warmup} warm-up steps, the configs' mini cards; "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    print(
        f"{'config':24s} {'variant':22s} {'threads':>7s} {'batch':>5s} {'steps/s':>8s} {'windows/s':>10s} {'x base':>7s} "
        f"{'GFLOP/step':>10s} {'mm GFLOP/s':>10s} {'FLOP util':>9s}"
    )
    for name in args.configs:
        variants = [v for v in args.variants if "ssm" in name or not v.startswith("scan-")]  # only an SSM has a scan
        # compiling variants (and an SSM's base, whose "auto" scan compiles) get 5 more warm-up steps
        runners = [prepare(name, v, args.warmup + (5 if "compile" in v or "ssm" in name else 0)) for v in variants]
        for _ in range(args.rounds):
            for runner in runners:
                runner.time(args.steps)
        base = next((r for r in runners if r.variant == "base"), None)
        for r in runners:
            ratio = r.windows_per_s / base.windows_per_s if base is not None else float("nan")
            print(
                f"{r.config:24s} {r.variant:22s} {r.threads:7d} {r.batch:5d} {r.steps_per_s:8.2f} {r.windows_per_s:10.1f} {ratio:7.2f} "
                f"{r.flops_per_step / 1e9:10.3f} {r.mm_flops_per_s / 1e9:10.1f} {100 * r.utilization:8.1f}%",
                flush=True,
            )


if __name__ == "__main__":
    main()
