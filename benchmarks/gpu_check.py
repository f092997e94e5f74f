"""The prepared GPU check: paper-scale 9x9 SSM-POMDiffuser training speed and memory, bf16 and compile on/off.

    bash benchmarks/gpu_run.sh                        # on a GPU machine: under 8 minutes
    python benchmarks/gpu_check.py --tiny             # the same code on CPU with a tiny model (tests)

It builds the mini 9x9 card into a fresh temporary Minari folder (64 maps x 1,000 steps; the GPU
machine has no network and no datasets), then trains `baselines/configs/memorymaze2d-9x9-ssm.toml`
(batch 256, L = 100, H = 64; the paper-scale model) on it, once per variant, each for at most
`--steps` steps or its share of `--minutes` (the compiled variant two shares, the others one):

* fp32: no autocast, no TF32;
* bf16: bf16 autocast with TF32 matmuls (the config's "auto" on CUDA);
* bf16-compile: the same under `torch.compile`; last, since the budget is checked between steps
  and a long compilation can outlast it (the lines before it are printed and reported by then).

Per variant it prints steps/s and windows/s over the steps after the first logging interval
(warm-up and compilation excluded), the peak GPU memory (torch.cuda.max_memory_allocated), the
last logged loss, and which SSM scan ran ("mamba" where mamba-ssm imports, else "parallel"). With
two or more GPUs (or `--ddp on`) it also trains 2 ranks under torchrun (NCCL; gloo on CPU) and prints
their steps/s. Figures, not assertions; the lines are also written to `--report` as JSON.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pomdiffuser.training import ConfigFile

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "baselines" / "configs" / "memorymaze2d-9x9-ssm.toml"
VARIANTS = {
    "fp32": {"precision": "fp32", "compile": False},
    "bf16": {"precision": "bf16", "compile": False},
    "bf16-compile": {"precision": "bf16", "compile": True},
}
LOG_EVERY = 25
# --tiny: a model of a few thousand weights on 2 episodes, so the whole check runs in seconds on CPU
TINY_MODEL = {
    "memory_args": {"d_model": 16, "num_layers": 1, "d_state": 4},
    "planner_args": {"d_model": 32, "num_layers": 1, "num_heads": 2},
    "diffusion": {"num_steps": 10},
    "inverse_dynamics": {"d_model": 16, "num_layers": 1, "num_heads": 2},
}


@dataclass(frozen=True)
class Speed:
    """One variant's figures."""

    variant: str
    device: str
    ranks: int
    steps: int
    steps_per_s: float
    windows_per_s: float
    peak_gpu_mb: float  # 0 off CUDA
    loss: float
    ssm_backend: str


def check_config(tiny: bool, out: Path, steps: int, minutes: float, variant: str, device: str) -> ConfigFile:
    """The paper-scale 9x9 SSM config on the mini card (or the tiny model), for one variant."""
    from pomdiffuser.training import read_config

    config = read_config(CONFIG)
    data = {"dataset": "memorymaze2d-9x9-mini"}
    train: dict[str, object] = {"steps": steps}
    run = {
        "max_minutes": minutes,
        "log_every": LOG_EVERY,
        "checkpoint_every": 10**9,
        "out_dir": str(out),
        "device": device,
        **VARIANTS[variant],
    }
    if tiny:
        data.update(episodes=2, context_length=12, horizon=8)
        train.update(batch_size=8, warmup_steps=2)
        run.update(num_workers=0, torch_threads=1, log_every=2)
        return config.with_overrides(data=data, train=train, run=run, model=TINY_MODEL)
    return config.with_overrides(data=data, train=train, run=run)


def speed_of(out: Path, variant: str, ranks: int, batch: int, device: str, backend: str) -> Speed:
    """Steps/s after the first logging interval of a finished run in `out`."""
    import torch

    rows = list(csv.DictReader(open(out / "log.csv"))) if (out / "log.csv").exists() else []
    if not rows:  # the budget ended inside the first logging interval (a long compile)
        return Speed(variant, device, ranks, 0, float("nan"), float("nan"), 0.0, float("nan"), backend)
    first, last = rows[0] if len(rows) > 1 else {"step": 0, "seconds": 0.0}, rows[-1]
    steps = int(last["step"]) - int(first["step"])
    rate = steps / max(float(last["seconds"]) - float(first["seconds"]), 1e-9)
    peak = torch.cuda.max_memory_allocated() / 2**20 if torch.cuda.is_available() else 0.0
    return Speed(variant, device, ranks, int(last["step"]), rate, rate * batch, peak, float(last["loss"]), backend)


def run_variants(a: argparse.Namespace, tmp: Path) -> list[Speed]:
    """Every variant in this process, one after the other, on one copy of the data."""
    import torch

    from pomdiffuser.memory.ssm import auto_backend
    from pomdiffuser.training import train
    from pomdiffuser.training.data import load_training_data
    from pomdiffuser.training.distributed import Ranks, rank_device

    device = rank_device(a.device, Ranks())
    # compilation takes the first step: the compiled variant gets two shares of the budget
    weight = {v: 2 if VARIANTS[v]["compile"] else 1 for v in a.variants}
    minutes = a.minutes / len(a.variants)
    t = time.perf_counter()
    first = check_config(a.tiny, tmp, a.steps, minutes, a.variants[0], a.device)
    data = load_training_data(first.experiment.data, progress=False, build=first.run.build)
    print(
        f"data: {data.dataset_id}, {len(data.arrays.obs):,} observations, ready in {time.perf_counter() - t:.0f} s",
        flush=True,
    )
    out = []
    for variant in a.variants:
        share = a.minutes * weight[variant] / sum(weight.values())
        config = check_config(a.tiny, tmp / variant, a.steps, share, variant, a.device)
        if torch.cuda.is_available():
            torch.cuda.reset_peak_memory_stats()
        train(config.experiment, config.run, progress=False, data=data)
        batch = config.experiment.train.batch_size
        speed = speed_of(tmp / variant, variant, 1, batch, str(device), auto_backend(device))
        out.append(speed)
        report(speed, a.report)
    return out


def run_ddp(a: argparse.Namespace, tmp: Path) -> Speed:
    """Two ranks under torchrun (this script as each rank), bf16 on CUDA; rank 0 reports."""
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc-per-node=2",
        __file__,
        "--rank",
        "--out",
        str(tmp / "ddp"),
        "--steps",
        str(a.steps),
        "--minutes",
        str(a.minutes),
        "--device",
        a.device,
        "--report",
        a.report or str(tmp / "ddp.jsonl"),
        *(["--tiny"] if a.tiny else []),
    ]
    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    subprocess.run(cmd, check=True, env=env, timeout=60 * a.minutes + 300)
    line = Path(a.report or tmp / "ddp.jsonl").read_text().splitlines()[-1]
    return Speed(**json.loads(line))


def rank_main(a: argparse.Namespace) -> None:
    """One rank of the DDP check: the bf16 variant (fp32 off CUDA) on the mini card."""
    from pomdiffuser.memory.ssm import auto_backend
    from pomdiffuser.training import train
    from pomdiffuser.training.distributed import Ranks, rank_device

    ranks = Ranks.from_env()
    device = rank_device(a.device, ranks)
    variant = "bf16" if device.type == "cuda" else "fp32"
    config = check_config(a.tiny, Path(a.out), a.steps, a.minutes, variant, a.device)
    cfg = config.experiment
    train(cfg, config.run, progress=False)
    if ranks.is_main:
        report(
            speed_of(
                Path(a.out), f"ddp-{variant}", ranks.world_size, cfg.train.batch_size, device.type, auto_backend(device)
            ),
            a.report,
            echo=False,
        )


def report(speed: Speed, path: str | None, echo: bool = True) -> None:
    """Print one result line (if `echo`) and append it to `path` as JSON."""
    if echo:
        print(
            f"{speed.variant:>13} {speed.device:>7} ranks={speed.ranks} steps={speed.steps:>5} "
            f"{speed.steps_per_s:8.2f} steps/s {speed.windows_per_s:10.0f} windows/s "
            f"peak GPU {speed.peak_gpu_mb:8.0f} MB loss {speed.loss:.4f} scan={speed.ssm_backend}",
            flush=True,
        )
    if path:
        with open(path, "a") as f:
            f.write(json.dumps(asdict(speed)) + "\n")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tiny", action="store_true", help="a tiny model on 2 episodes (the CPU test of this script)")
    p.add_argument("--steps", type=int, default=400, help="steps per variant at most")
    p.add_argument("--minutes", type=float, default=6.0, help="training budget of all variants together")
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--device", default="auto")
    p.add_argument("--ddp", choices=["auto", "on", "off"], default="auto", help="auto: when there are 2+ GPUs")
    p.add_argument("--report", help="append each result to this file as a JSON line")
    p.add_argument("--rank", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--out", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.rank:
        rank_main(a)
        return
    import torch

    with tempfile.TemporaryDirectory(prefix="gpu-check-") as tmp:
        # a private dataset folder and array cache: the check never touches the user's datasets
        os.environ.setdefault("MINARI_DATASETS_PATH", str(Path(tmp) / "minari"))
        os.environ.setdefault("POMDP_BENCH_CACHE", str(Path(tmp) / "cache"))
        gpus = torch.cuda.device_count()
        name = torch.cuda.get_device_name(0) if gpus else "no GPU"
        print(
            f"torch {torch.__version__}, {gpus} GPU(s): {name}; config {CONFIG.name}{' (tiny)' if a.tiny else ''}",
            flush=True,
        )
        ddp = a.ddp == "on" or (a.ddp == "auto" and gpus >= 2)
        total = a.minutes
        shares = sum(2 if VARIANTS[v]["compile"] else 1 for v in a.variants) + ddp  # the DDP check: one share
        a.minutes = total * (shares - ddp) / shares
        run_variants(a, Path(tmp))
        if ddp:
            a.minutes = total / shares
            report(run_ddp(a, Path(tmp)), None)


if __name__ == "__main__":
    main()
