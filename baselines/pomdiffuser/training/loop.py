"""The training loop, CleanRL style: one function, read top to bottom.

    from pomdiffuser.training import load_config, train
    result = train(load_config("baselines/configs/memorymaze2d-9x9-ssm-cpu.toml"))

Files in the run's out dir:

* ``model.pt``: the EMA weights as an agent checkpoint (`pomdiffuser.agent:load` reads it), with
  the model config, the experiment config, the dataset id, env id and observation layout.
* ``train_state.pt``: everything to resume exactly (raw and EMA weights, AdamW and LR-schedule
  state, the sampler's and torch's RNG states, the step). Running `train` again on the same out
  dir continues from it; a resumed run equals an uninterrupted one (CPU, `num_workers = 0`).
* ``log.csv``: one row every `log_every` steps (step, loss terms, lr, grad norm, steps/s, seconds).
* ``config.toml``-equivalent ``config.json``: the resolved experiment config.
"""
from __future__ import annotations

import copy
import csv
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pomdiffuser.batch import to_torch
from pomdiffuser.config_io import config_to_dict
from pomdiffuser.model_base import PlanningModel
from pomdiffuser.torch_data import WindowDataset, infinite, window_loader
from pomdiffuser.training.build import build_model
from pomdiffuser.training.config import DataConfig, ExperimentConfig, ModelConfig
from pomdiffuser.training.data import TrainingData, load_training_data
from pomdiffuser.training.run_folder import check_run_start

MODEL_FILE = "model.pt"
STATE_FILE = "train_state.pt"
LOG_FILE = "log.csv"


@dataclass(frozen=True)
class TrainResult:
    """Where a run wrote its files and how it ended."""

    out_dir: Path
    checkpoint: Path  # model.pt, the agent checkpoint
    step: int  # the last completed step
    loss: float  # mean loss of the last logging interval
    seconds: float  # wall time of this call
    stopped_early: bool  # the time budget or `stop_after` ended the run before `steps`


def resolve_device(name: str) -> torch.device:
    """'auto' -> cuda if available, else cpu."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def lr_factor(step: int, warmup: int, total: int, min_ratio: float) -> float:
    """Linear warmup to 1 over `warmup` steps, then a cosine from 1 down to `min_ratio` at `total`."""
    if warmup > 0 and step < warmup:
        return (step + 1) / warmup
    progress = min(1.0, (step - warmup) / max(1, total - warmup))
    return min_ratio + (1 - min_ratio) * 0.5 * (1 + math.cos(math.pi * progress))


@torch.no_grad()
def ema_update(ema: torch.nn.Module, model: torch.nn.Module, decay: float) -> None:
    """ema <- decay * ema + (1 - decay) * model for float parameters; buffers are copied."""
    e_params = [p for p in ema.parameters()]
    m_params = [p for p in model.parameters()]
    torch._foreach_mul_(e_params, decay)
    torch._foreach_add_(e_params, m_params, alpha=1 - decay)
    for eb, mb in zip(ema.buffers(), model.buffers()):
        eb.copy_(mb)


def agent_checkpoint(model: PlanningModel, cfg: ExperimentConfig, data: TrainingData, step: int) -> dict:
    """The blob `model.pt` holds: `pomdiffuser.load_checkpoint` reads its class/config/state_dict."""
    goal_mean, goal_std = data.goal_stats(cfg.data.min_std)
    return {
        "class": type(model).__name__,
        "config": config_to_dict(model.config),
        "state_dict": model.state_dict(),
        "experiment": cfg.to_dict(),
        "dataset_id": data.dataset_id,
        "env_id": data.env_id,
        "layout": data.layout.to_dict(),
        # also in the state_dict now (the model normalizes its goal); kept for older readers
        "goal_mean": torch.from_numpy(goal_mean),
        "goal_std": torch.from_numpy(goal_std),
        "step": step,
    }


def _save(blob: dict, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(blob, tmp)
    os.replace(tmp, path)


def _read_log(path: Path, upto: int) -> list[dict]:
    """Rows of an existing log up to step `upto` (a resumed run rewrites what came after)."""
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [r for r in csv.DictReader(f) if int(r["step"]) <= upto]


def _write_log(path: Path, rows: list[dict]) -> None:
    if not rows:
        return
    fields = list(rows[0].keys())
    for r in rows:
        fields += [k for k in r if k not in fields]
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def model_for_data(model_cfg: ModelConfig, data_cfg: DataConfig, data: TrainingData) -> PlanningModel:
    """The model `model_cfg` names, sized for `data`, with its normalizers and observation range set."""
    model = build_model(model_cfg, data.layout.obs_dim, data.action, data.layout.goal_dim, data_cfg.horizon,
                        static_columns=data.layout.static_columns, goal_columns=data.layout.reached_goal_columns)
    model.set_normalizer(torch.from_numpy(data.obs_mean), torch.from_numpy(data.obs_std), min_std=data_cfg.min_std)
    model.set_goal_normalizer(*(torch.from_numpy(a) for a in data.goal_stats(data_cfg.min_std)))
    model.set_obs_range(torch.from_numpy(data.arrays.obs.min(0).astype(np.float32)),
                        torch.from_numpy(data.arrays.obs.max(0).astype(np.float32)))
    return model


def train(cfg: ExperimentConfig, progress: bool = True, stop_after: int | None = None,
          data: TrainingData | None = None) -> TrainResult:
    """Train `cfg`'s model; resume from `cfg.out_dir`/train_state.pt if it exists.

    stop_after: end this call after that many steps in total (a simulated interruption; the
    schedule still runs to `cfg.train.steps`). `data`: an already loaded dataset (tests, quickstart).
    """
    check_run_start(cfg, data)
    t0 = time.perf_counter()
    tc = cfg.train
    out = cfg.out_dir
    out.mkdir(parents=True, exist_ok=True)
    if tc.torch_threads > 0:
        torch.set_num_threads(tc.torch_threads)
    device = resolve_device(tc.device)

    # --- seeding: numpy for the windows, one torch generator for the diffusion noise ---------------
    torch.manual_seed(tc.seed)
    np.random.seed(tc.seed)
    noise_gen = torch.Generator(device=device).manual_seed(tc.seed + 1)

    # --- data ------------------------------------------------------------------------------------
    data = data if data is not None else load_training_data(cfg.data, progress=progress)
    dataset = WindowDataset(data.arrays, cfg.data.context_length, cfg.data.horizon, tc.batch_size,
                            seed=tc.seed, goal=cfg.data.goal, min_context=cfg.data.min_context,
                            stop_at_goal=cfg.data.stop_at_goal, plan_starts=cfg.data.plan_starts,
                            plan_reaches_goal=cfg.data.plan_reaches_goal)

    # --- model, EMA, optimizer, schedule ---------------------------------------------------------
    model = model_for_data(cfg.model, cfg.data, data).to(device)
    ema = copy.deepcopy(model).requires_grad_(False)
    opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, betas=tc.betas, weight_decay=tc.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: lr_factor(s, tc.warmup_steps, tc.steps, tc.min_lr_ratio))
    latent = getattr(model, "latent", False)
    ae_steps = cfg.model.autoencoder_steps if latent else 0

    # --- resume ----------------------------------------------------------------------------------
    step = 0
    state_path = out / STATE_FILE
    if state_path.exists():
        st = torch.load(state_path, map_location=device, weights_only=False)
        model.load_state_dict(st["model"])
        ema.load_state_dict(st["ema"])
        opt.load_state_dict(st["optimizer"])
        sched.load_state_dict(st["scheduler"])
        dataset.set_state(st["sampler"])
        torch.set_rng_state(st["torch_rng"])
        noise_gen.set_state(st["noise_rng"].to("cpu") if device.type == "cpu" else st["noise_rng"])
        step = int(st["step"])
    if latent and step >= ae_steps:
        model.autoencoder.requires_grad_(False)
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2))

    def save_all() -> None:
        _save({"step": step, "model": model.state_dict(), "ema": ema.state_dict(), "optimizer": opt.state_dict(),
               "scheduler": sched.state_dict(), "sampler": dataset.state(), "torch_rng": torch.get_rng_state(),
               "noise_rng": noise_gen.get_state(), "experiment": cfg.to_dict()}, state_path)
        _save(agent_checkpoint(ema if tc.ema_decay > 0 else model, cfg, data, step), out / MODEL_FILE)

    rows = _read_log(out / LOG_FILE, step)
    writer = None
    if tc.tensorboard:
        try:
            from torch.utils.tensorboard import SummaryWriter

            writer = SummaryWriter(str(out / "tensorboard"))
        except ImportError:
            print("tensorboard is not installed; logging to log.csv only (pip install tensorboard)")

    from tqdm.auto import tqdm

    end = min(tc.steps, stop_after) if stop_after is not None else tc.steps
    # Off a terminal (nohup, CI logs) redraw rarely, so the log does not fill with carriage returns.
    bar = tqdm(total=tc.steps, initial=step, disable=not progress, desc=cfg.name, dynamic_ncols=True,
               mininterval=0.1 if sys.stderr.isatty() else 60.0)
    batches = infinite(window_loader(dataset, tc.num_workers))
    sums: dict[str, float] = {}
    count, last_loss, tick, stopped = 0, float("nan"), time.perf_counter(), False
    model.train()
    while step < end:
        if tc.max_minutes > 0 and time.perf_counter() - t0 > 60 * tc.max_minutes:
            stopped = True
            break
        batch = to_torch(next(batches), device)

        # --- one gradient step --------------------------------------------------------------------
        if step < ae_steps:  # stage 1 of latent planning: the plan autoencoder alone
            terms = {"autoencoder": model.autoencoder_loss(batch)}
        else:
            terms = model.loss_terms(batch, generator=noise_gen)
        loss = sum(terms.values())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(model.parameters(), tc.grad_clip if tc.grad_clip > 0 else float("inf"))
        opt.step()
        sched.step()
        step += 1
        if tc.ema_decay > 0:
            ema_update(ema, model, 0.0 if step <= tc.ema_start else tc.ema_decay)
        if latent and step == ae_steps:  # stage 1 done: freeze the autoencoder, scale its latents
            model.autoencoder.requires_grad_(False)
            model.fit_latent_scale(batch.plan_obs)
            ema.load_state_dict(model.state_dict())  # the EMA planner starts from the frozen autoencoder

        # --- logging and checkpoints --------------------------------------------------------------
        for k, v in terms.items():
            sums[k] = sums.get(k, 0.0) + float(v.detach())
        sums["grad_norm"] = sums.get("grad_norm", 0.0) + float(grad_norm)
        count += 1
        bar.update(1)
        if step % tc.log_every == 0 or step == end:
            now = time.perf_counter()
            row = {"step": step, "loss": sum(v for k, v in sums.items() if k != "grad_norm") / count}
            row.update({k: v / count for k, v in sums.items()})
            row.update({"lr": sched.get_last_lr()[0], "steps_per_s": count / max(now - tick, 1e-9),
                        "seconds": now - t0})
            rows.append({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
            _write_log(out / LOG_FILE, rows)
            if writer is not None:
                for k, v in row.items():
                    if k != "step":
                        writer.add_scalar(k, v, step)
            last_loss = row["loss"]
            bar.set_postfix(loss=f"{last_loss:.4f}")
            sums, count, tick = {}, 0, now
        if step % tc.checkpoint_every == 0:
            save_all()
    bar.close()
    save_all()
    if writer is not None:
        writer.close()
    return TrainResult(out_dir=out, checkpoint=out / MODEL_FILE, step=step, loss=last_loss,
                       seconds=time.perf_counter() - t0, stopped_early=stopped or step < tc.steps)
