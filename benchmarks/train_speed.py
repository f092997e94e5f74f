"""Training speed of the maze CPU configs: gradient steps/s and windows/s, variants side by side in one run.

    python benchmarks/train_speed.py                                   # every 9x9 CPU config, 1 thread
    python benchmarks/train_speed.py --configs ssm tf-odometry --variants base batch128 compile --steps 30
    python benchmarks/train_speed.py --configs longhorizon-ssm longhorizon-latent-ssm --variants base width2x

For each config (baselines/configs/memorymaze2d-9x9-NAME-cpu.toml) and each variant, it builds the
model on the config's mini card (the same windows, shapes and model as the full card; only the data
is smaller), runs `--warmup` untimed gradient steps, then times `--steps` steps of sampling + forward
+ backward + AdamW, exactly what `pomdp-bench train` does per step. Variants:

* base: the config as shipped (its batch size, eager PyTorch, its torch_threads);
* batch128: batch 128 (more windows per step: the per-step overhead is paid once per 128 windows);
* compile: `torch.compile` of the model's loss (inductor on CPU; the first steps compile);
* threads2: two torch threads (on a machine with another job running, this competes with it);
* scan-compiled: the SSM configs with `backend = "compiled"` (the scan in torch.compile'd blocks
  of steps; the first steps compile, then are timed);
* scan-compiled-threads2: both, the fastest set-up this CPU has for an SSM config (the others
  skip it);
* width2x: every width (`d_model` of the memory, the planner, the inverse dynamics and a
  homogeneous model) doubled: how a model's cost grows with its size (section 5.5);
* denormals: float32 denormals left on (every variant else flushes them, as `pomdp-bench train`
  does on CPU: an SSM's fast-decaying modes drive its state into denormals, which x86 multiplies
  tens of times slower).

Figures, not assertions. The ratio columns compare each variant with `base` of the same config,
measured in the same process, one after the other.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import torch

from pomdiffuser.batch import to_torch
from pomdiffuser.torch_data import WindowDataset
from pomdiffuser.training.config import load_config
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
    "batch128",
    "compile",
    "scan-compiled",
    "threads2",
    "scan-compiled-threads2",
    "width2x",
    "denormals",
)
WIDTH_TABLES = ("memory_args", "planner_args", "inverse_dynamics", "args")  # the model tables with a d_model


@dataclasses.dataclass(frozen=True)
class Speed:
    """One timed run."""

    config: str
    variant: str
    batch: int
    steps_per_s: float
    windows_per_s: float


def doubled(table: dict | None) -> dict | None:
    """A model table with its d_model doubled (None and tables without one unchanged)."""
    if not table or "d_model" not in table:
        return table
    return {**table, "d_model": 2 * table["d_model"]}


def time_config(name: str, variant: str, steps: int, warmup: int) -> Speed:
    cfg = load_config(CONFIGS / f"memorymaze2d-9x9-{name}-cpu.toml")
    data_cfg = dataclasses.replace(cfg.data, dataset=f"{cfg.data.dataset}-mini", build=False)
    batch = 128 if variant == "batch128" else cfg.train.batch_size
    torch.set_num_threads(2 if variant.endswith("threads2") else max(cfg.train.torch_threads, 1))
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
        plan_reaches_goal=data_cfg.plan_reaches_goal,
    ).sampler
    model_cfg = cfg.model
    if variant.startswith("scan-compiled"):
        model_cfg = dataclasses.replace(model_cfg, memory_args={**model_cfg.memory_args, "backend": "compiled"})
    if variant == "width2x":
        model_cfg = dataclasses.replace(model_cfg, **{t: doubled(getattr(model_cfg, t)) for t in WIDTH_TABLES})
    model = model_for_data(model_cfg, data_cfg, data)
    if getattr(model, "autoencoder", None) is not None:  # latent planning: time stage 2, the autoencoder frozen
        model.autoencoder.requires_grad_(False)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.train.lr)
    noise = torch.Generator().manual_seed(1)
    loss_fn = model.loss
    if variant == "compile":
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
    start = time.perf_counter()
    for _ in range(steps):
        one_step()
    seconds = time.perf_counter() - start
    return Speed(name, variant, batch, steps / seconds, steps * batch / seconds)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", nargs="+", default=list(NAMES), choices=NAMES)
    ap.add_argument("--variants", nargs="+", default=["base", "batch128"], choices=VARIANTS)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=3)
    args = ap.parse_args()
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads available; {args.steps} timed steps "
        f"after {args.warmup} warm-up steps, the configs' mini cards"
    )
    print(f"{'config':24s} {'variant':9s} {'batch':>5s} {'steps/s':>8s} {'windows/s':>10s} {'x base':>7s}")
    for name in args.configs:
        base = None
        for variant in args.variants:
            if variant.startswith("scan-compiled") and "ssm" not in name:
                continue  # only an SSM memory has a scan
            s = time_config(name, variant, args.steps, args.warmup + (5 if "compile" in variant else 0))
            base = s if variant == "base" else base
            ratio = s.windows_per_s / base.windows_per_s if base is not None else float("nan")
            print(
                f"{s.config:24s} {s.variant:9s} {s.batch:5d} {s.steps_per_s:8.2f} {s.windows_per_s:10.1f} {ratio:7.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
