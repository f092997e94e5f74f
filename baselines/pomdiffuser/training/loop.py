"""The training loop, CleanRL style: `train` reads top to bottom, one helper per stage of it.

    from pomdiffuser.training import read_config, train
    config = read_config("baselines/configs/memorymaze2d-9x9-ssm-cpu.toml")
    result = train(config.experiment, config.run)

The same function is every rank of a data-parallel run (`distributed.py`): under torchrun it joins
the process group, each rank draws its own windows, DDP averages the gradients, and rank 0 alone
writes the files below. The global batch is `[train] batch_size`, cut into ranks x `[run] micro_batches`
*window streams* of equal size; stream s draws its windows and its diffusion noise from seeds of
its own (stream 0 from `seed` itself), so a run is reproducible for a given number of streams, and
one process with `micro_batches = N` computes the same steps as N ranks.

Files in the run's out dir:

* ``model.pt``: the EMA weights as an agent checkpoint (`pomdiffuser.agent:load` reads it), with
  the model config, the experiment config, the dataset id, env id and observation layout.
* ``train_state.pt``: everything to resume exactly (raw and EMA weights, AdamW and LR-schedule
  state, every stream's sampler and noise RNG states, torch's RNG state, the step). Running `train`
  again on the same out dir continues from it, with the same number of window streams; a resumed
  run equals an uninterrupted one (CPU, `num_workers = 0`).
* ``log.csv``: one row every `log_every` steps (step, loss terms, lr, grad norm, steps/s, and the
  seconds of training in this call, not counting the data load or build).
* ``config.json``: the resolved experiment config, and beside it (key ``run``) the [run] options
  this call trained with, `torch_threads` the count it used (the checkpoints store the experiment
  alone: the options change how a run goes, not what it trains).
"""

from __future__ import annotations

import contextlib
import copy
import csv
import dataclasses
import json
import math
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from pomdiffuser.batch import TorchBatch, to_torch
from pomdiffuser.config_io import config_to_dict
from pomdiffuser.layers import seal_for_compile
from pomdiffuser.memory.ssm import prefer_compiled_scan
from pomdiffuser.model_base import PlanningModel
from pomdiffuser.torch_data import WindowDataset, infinite, window_loader
from pomdiffuser.training.build import build_model
from pomdiffuser.training.config import DataConfig, ExperimentConfig, ModelConfig, TrainConfig
from pomdiffuser.training.data import MIN_STD, TrainingData, load_training_data
from pomdiffuser.training.distributed import Ranks, rank_device, start_process_group
from pomdiffuser.training.run_folder import check_run_start
from pomdiffuser.training.run_options import RunOptions
from pomdp_plan_bench.data.windows import WindowBatch
from pomdp_plan_bench.errors import DistributedTrainingError, InvalidTrainConfig
from pomdp_plan_bench.fileio import atomic_path

MODEL_FILE = "model.pt"
STATE_FILE = "train_state.pt"
LOG_FILE = "log.csv"
# AdamW and its schedule's settings that no experiment changed: fixed, so a config states what varies
BETAS = (0.9, 0.999)
WEIGHT_DECAY = 1e-4
MIN_LR_RATIO = 0.1  # the cosine decays the rate to lr * MIN_LR_RATIO at [train] steps


@dataclass(frozen=True)
class TrainResult:
    """Where a run wrote its files and how it ended."""

    out_dir: Path
    checkpoint: Path  # model.pt, the agent checkpoint
    step: int  # the last completed step
    loss: float  # mean loss of the last logging interval
    seconds: float  # wall time of this call
    stopped_early: bool  # the time budget or `stop_after` ended the run before `steps`


def autocast_dtype(device: torch.device, precision: str) -> torch.dtype | None:
    """The autocast dtype of `precision` on `device` (None: plain fp32); on CUDA also turns TF32 matmuls on.

    "auto" is bf16 on CUDA and fp32 elsewhere; "bf16" autocasts on any device (CPU too, slowly).
    """
    if precision == "fp32" or (precision == "auto" and device.type != "cuda"):
        return None
    if device.type == "cuda":
        # the fp32 work that autocast leaves (reductions, the SSM scan) may use TF32 tensor cores
        if hasattr(torch.backends.cuda.matmul, "fp32_precision"):
            torch.backends.cuda.matmul.fp32_precision = "tf32"
            torch.backends.cudnn.conv.fp32_precision = "tf32"
        else:
            torch.backends.cuda.matmul.allow_tf32 = True
            torch.backends.cudnn.allow_tf32 = True
    return torch.bfloat16


def stream_seeds(seed: int, stream: int) -> tuple[int, int]:
    """(window seed, noise seed) of window stream `stream`; stream 0 keeps a one-process run's (seed, seed + 1)."""
    if stream == 0:
        return seed, seed + 1
    a, b = np.random.SeedSequence([seed, stream]).generate_state(2)
    return int(a), int(b)


@dataclass
class WindowStream:
    """One of the global batch's shares: its windows and the generator of its diffusion noise."""

    index: int  # 0 .. ranks x micro_batches - 1
    dataset: WindowDataset
    noise: torch.Generator
    batches: Iterator[WindowBatch | TorchBatch]


def window_streams(
    cfg: ExperimentConfig, run: RunOptions, data: TrainingData, ranks: Ranks, device: torch.device
) -> list[WindowStream]:
    """This rank's micro_batches streams, each of batch_size / (ranks x micro_batches) windows."""
    tc, dc = cfg.train, cfg.data
    total = ranks.world_size * run.micro_batches
    if tc.batch_size % total:
        raise InvalidTrainConfig(
            f"[train] batch_size = {tc.batch_size} does not split over {ranks.world_size} rank(s) x [run] "
            f"micro_batches = {run.micro_batches}; use a batch_size divisible by {total}."
        )
    pin = device.type == "cuda"  # page-locked host batches, copied to the GPU without blocking
    streams = []
    for index in range(ranks.rank * run.micro_batches, (ranks.rank + 1) * run.micro_batches):
        window_seed, noise_seed = stream_seeds(tc.seed, index)
        dataset = WindowDataset(
            data.arrays,
            dc.context_length,
            dc.horizon,
            tc.batch_size // total,
            seed=window_seed,
            goal=dc.goal,
            min_context=dc.min_context,
            stop_at_goal=dc.stop_at_goal,
            plan_starts=dc.plan_starts,
        )
        noise = torch.Generator(device=device).manual_seed(noise_seed)
        streams.append(WindowStream(index, dataset, noise, infinite(window_loader(dataset, run.num_workers, pin))))
    return streams


def _on_device(batch: WindowBatch | TorchBatch, device: torch.device) -> TorchBatch:
    if isinstance(batch, TorchBatch):  # pinned host tensors
        return batch.to(device, non_blocking=True)
    return to_torch(batch, device)


class Objective(nn.Module):
    """The model's training loss as `forward`, so that DDP (and torch.compile) see the call."""

    def __init__(self, model: PlanningModel, autoencoder_stage: bool) -> None:
        super().__init__()
        self.model = model
        self.autoencoder_stage = autoencoder_stage

    def forward(self, batch: TorchBatch, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        if self.autoencoder_stage:  # stage 1 of latent planning: the plan autoencoder alone
            return {"autoencoder": self.model.autoencoder_loss(batch)}
        return self.model.loss_terms(batch, generator=generator)


def objective_for(
    model: PlanningModel, autoencoder_stage: bool, run: RunOptions, ranks: Ranks, device: torch.device
) -> nn.Module:
    """The loss module one step calls: wrapped in DDP across ranks, compiled if asked."""
    objective: nn.Module = Objective(model, autoencoder_stage)
    if ranks.distributed:
        # stage 1 leaves the planner without gradients; DDP must be told to expect that
        objective = DistributedDataParallel(
            objective,
            device_ids=[device.index] if device.type == "cuda" else None,
            find_unused_parameters=autoencoder_stage,
        )
    if run.compile:
        seal_for_compile()
        objective = torch.compile(objective)
    return objective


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
    return {
        "class": type(model).__name__,
        "config": config_to_dict(model.config),
        "state_dict": model.state_dict(),
        "experiment": cfg.to_dict(),
        "dataset_id": data.dataset_id,
        "env_id": data.env_id,
        "layout": data.layout.to_dict(),
        "step": step,
    }


def _gather(obj: Any, ranks: Ranks) -> list:
    """Every rank's `obj`, in rank order (a collective: every rank calls it)."""
    if not ranks.distributed:
        return [obj]
    out: list = [None] * ranks.world_size
    dist.all_gather_object(out, obj)
    return out


def _save(blob: dict, path: Path) -> None:
    with atomic_path(path) as tmp:
        torch.save(blob, tmp)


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
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)


def model_for_data(model_cfg: ModelConfig, data_cfg: DataConfig, data: TrainingData) -> PlanningModel:
    """The model `model_cfg` names, sized for `data`, with its normalizers and observation range set."""
    model = build_model(
        model_cfg,
        data.layout.obs_dim,
        data.action,
        data.layout.goal_dim,
        data_cfg.horizon,
        static_columns=data.layout.static_columns,
    )
    model.set_normalizer(torch.from_numpy(data.obs_mean), torch.from_numpy(data.obs_std), min_std=MIN_STD)
    model.set_goal_normalizer(*(torch.from_numpy(a) for a in data.goal_stats()))
    model.set_obs_range(
        torch.from_numpy(data.arrays.obs.min(0).astype(np.float32)),
        torch.from_numpy(data.arrays.obs.max(0).astype(np.float32)),
    )
    if model.plans_actions:
        model.set_action_stats(torch.from_numpy(np.asarray(data.arrays.actions, np.float32)), min_std=MIN_STD)
    return model


def _flushing_denormals() -> bool:
    """Whether this thread flushes float32 denormals to zero now (a denormal times one gives 0)."""
    return bool((torch.tensor([1e-39], dtype=torch.float32) * 1.0).item() == 0.0)


@contextlib.contextmanager
def denormals_flushed(enabled: bool) -> Iterator[None]:
    """Flush float32 denormals to zero inside the block, and restore the caller's setting after.

    An SSM's fast-decaying modes drive its state into denormals, which x86 multiplies tens of times
    slower; flushing changes values below 1e-38 only (docs/results.md, training speed: 1.4x a step
    at d_state 64). The setting is the thread's floating-point state, which other code in the same
    process (hypothesis, numpy) relies on, so it must not outlive the run.
    """
    if not enabled or _flushing_denormals():
        yield
        return
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


def train(
    cfg: ExperimentConfig,
    run: RunOptions | None = None,
    progress: bool = True,
    stop_after: int | None = None,
    data: TrainingData | None = None,
) -> TrainResult:
    """Train `cfg`'s model as `run` says; resume from the run's out dir's train_state.pt if it exists.

    stop_after: end this call after that many steps in total (a simulated interruption; the
    schedule still runs to `cfg.train.steps`). `data`: an already loaded dataset (tests, quickstart).
    Under torchrun this is one rank of a data-parallel run (module docstring).
    """
    run = run if run is not None else RunOptions()
    check_run_start(cfg, run.out_dir_for(cfg.name), data)
    t0 = time.perf_counter()
    ranks = Ranks.from_env()
    device = rank_device(run.device, ranks)
    own_group = start_process_group(ranks, device, run.dist_timeout_minutes)
    try:
        with denormals_flushed(device.type == "cpu"):
            return _train(cfg, run, ranks, device, t0, progress, stop_after, data)
    except (dist.DistError, RuntimeError) as e:
        if not ranks.distributed or not _is_collective_failure(e):
            raise
        raise DistributedTrainingError(
            f"a collective failed ({str(e).splitlines()[0][:200]}): another rank died, or stalled "
            f"longer than [run] dist_timeout_minutes = {run.dist_timeout_minutes}."
        ) from e
    finally:
        if own_group:
            dist.destroy_process_group()


def _train(
    cfg: ExperimentConfig,
    run: RunOptions,
    ranks: Ranks,
    device: torch.device,
    t0: float,
    progress: bool,
    stop_after: int | None,
    data: TrainingData | None,
) -> TrainResult:
    """The run itself, once this rank has its device and its process group (see `train`)."""
    tc = cfg.train
    out = run.out_dir_for(cfg.name)
    if run.torch_threads > 0:
        torch.set_num_threads(run.torch_threads)
    amp_dtype = autocast_dtype(device, run.precision)

    # --- seeding: numpy for the windows, one torch generator per window stream for the noise -----
    torch.manual_seed(tc.seed)
    np.random.seed(tc.seed)

    # --- data: the local rank 0 builds what is missing (dataset, flat copy) before the others read it
    data = data if data is not None else _load_in_turn(cfg.data, run, ranks, progress)
    streams = window_streams(cfg, run, data, ranks, device)

    # --- model, EMA, optimizer, schedule ---------------------------------------------------------
    model = model_for_data(cfg.model, cfg.data, data).to(device)
    prefer_compiled_scan(model, device, cfg.train.steps)  # "auto" SSM scans compile where a run pays for it
    ema = copy.deepcopy(model).requires_grad_(False)
    opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, betas=BETAS, weight_decay=WEIGHT_DECAY)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, tc.warmup_steps, tc.steps, MIN_LR_RATIO))
    latent = model.latent
    ae_steps = cfg.model.autoencoder_steps if latent else 0

    # --- resume ----------------------------------------------------------------------------------
    out.mkdir(parents=True, exist_ok=True)  # only once the data loaded: a bad dataset leaves no folder
    state_path = out / STATE_FILE
    step = _resume(state_path, model, ema, opt, sched, streams, ranks, device) if state_path.exists() else 0
    if latent and step >= ae_steps:
        model.autoencoder.requires_grad_(False)
    objective = objective_for(model, step < ae_steps, run, ranks, device)
    if ranks.is_main:
        # the threads it ran on, not 0: the record says how the run went
        used = {**dataclasses.asdict(run), "torch_threads": torch.get_num_threads()}
        (out / "config.json").write_text(json.dumps({**cfg.to_dict(), "run": used}, indent=2))

    def save_all() -> None:  # a collective: every rank hands rank 0 its streams' RNG states
        states = _gather(
            {
                "sampler": {s.index: s.dataset.state() for s in streams},
                "noise_rng": {s.index: s.noise.get_state() for s in streams},
                "torch_rng": torch.get_rng_state(),
            },
            ranks,
        )
        if not ranks.is_main:
            return
        n = len(states) * run.micro_batches
        sampler = [next(st["sampler"][i] for st in states if i in st["sampler"]) for i in range(n)]
        noise = [next(st["noise_rng"][i] for st in states if i in st["noise_rng"]) for i in range(n)]
        _save(
            {
                "step": step,
                "model": model.state_dict(),
                "ema": ema.state_dict(),
                "optimizer": opt.state_dict(),
                "scheduler": sched.state_dict(),
                "sampler": sampler,
                "noise_rng": noise,
                "torch_rng": [st["torch_rng"] for st in states],
                "world_size": ranks.world_size,
                "micro_batches": run.micro_batches,
                "experiment": cfg.to_dict(),
            },
            state_path,
        )
        _save(agent_checkpoint(ema if tc.ema_decay > 0 else model, cfg, data, step), out / MODEL_FILE)

    logger = _Logger(out, step, run, ranks)
    from tqdm.auto import tqdm

    end = min(tc.steps, stop_after) if stop_after is not None else tc.steps
    # Off a terminal (nohup, CI logs) redraw rarely, so the log does not fill with carriage returns.
    bar = tqdm(
        total=tc.steps,
        initial=step,
        disable=not (progress and ranks.is_main),
        desc=cfg.name,
        dynamic_ncols=True,
        mininterval=0.1 if sys.stderr.isatty() else 60.0,
    )
    sums: dict[str, torch.Tensor] = {}
    # The training clock (max_minutes, the log's seconds) starts here: building or loading the data
    # can take longer than a budget meant for the gradient steps.
    started = time.perf_counter()
    count, last_loss, tick, stopped = 0, float("nan"), started, False
    model.train()
    while step < end:
        if _out_of_time(started, run, ranks, device, step):
            stopped = True
            break

        # --- one gradient step over this rank's streams (DDP averages it over the ranks) ----------
        terms, grad_norm, last_batch = _gradient_step(objective, streams, model, opt, tc, device, amp_dtype)
        sched.step()
        step += 1
        if tc.ema_decay > 0:
            ema_update(ema, model, tc.ema_decay)
        if latent and step == ae_steps:  # stage 1 done: freeze the autoencoder, scale its latents
            model.autoencoder.requires_grad_(False)
            model.fit_latent_scale(last_batch.plan_obs)
            if ranks.distributed:  # one scale for all: rank 0's
                for buf in model.buffers():
                    dist.broadcast(buf, 0)
            ema.load_state_dict(model.state_dict())  # the EMA planner starts from the frozen autoencoder
            objective = objective_for(model, False, run, ranks, device)

        # --- logging and checkpoints --------------------------------------------------------------
        for k, v in terms.items():
            sums[k] = sums[k] + v if k in sums else v
        sums["grad_norm"] = sums["grad_norm"] + grad_norm if "grad_norm" in sums else grad_norm
        count += 1
        bar.update(1)
        if step % run.log_every == 0 or step == end:
            now = time.perf_counter()
            means = _mean_over_ranks({k: v / count for k, v in sums.items()}, ranks)
            row = {
                "step": step,
                "loss": sum(v for k, v in means.items() if k != "grad_norm"),
                **means,
                "lr": sched.get_last_lr()[0],
                "steps_per_s": count / max(now - tick, 1e-9),
                "seconds": now - started,
            }
            logger.write(row)
            last_loss = row["loss"]
            bar.set_postfix(loss=f"{last_loss:.4f}")
            sums, count, tick = {}, 0, now
        if step % run.checkpoint_every == 0:
            save_all()
    bar.close()
    save_all()
    logger.close()
    if ranks.distributed:  # the files exist for every rank once it returns
        dist.barrier()
    return TrainResult(
        out_dir=out,
        checkpoint=out / MODEL_FILE,
        step=step,
        loss=last_loss,
        seconds=time.perf_counter() - t0,
        stopped_early=stopped or step < tc.steps,
    )


def _is_collective_failure(e: BaseException) -> bool:
    """A torch.distributed error, or the RuntimeError gloo raises when a peer is gone or late."""
    if isinstance(e, dist.DistError):
        return True
    text = str(e)
    return any(
        s in text for s in ("gloo", "Gloo", "NCCL", "Timed out", "Connection closed by peer", "Connection reset")
    )


def _load_in_turn(cfg: DataConfig, run: RunOptions, ranks: Ranks, progress: bool) -> TrainingData:
    """The training data; across ranks, each machine's local rank 0 first (it builds what is missing)."""
    mmap = run.arrays == "mmap" or (run.arrays == "auto" and ranks.local_world_size > 1)
    if not ranks.distributed:
        return load_training_data(cfg, progress=progress, mmap=mmap, build=run.build)
    first = ranks.local_rank == 0
    data = load_training_data(cfg, progress=progress and first, mmap=mmap, build=run.build) if first else None
    dist.barrier()
    return data if data is not None else load_training_data(cfg, progress=False, mmap=mmap)


def _resume(
    path: Path,
    model: PlanningModel,
    ema: PlanningModel,
    opt: torch.optim.Optimizer,
    sched: torch.optim.lr_scheduler.LRScheduler,
    streams: list[WindowStream],
    ranks: Ranks,
    device: torch.device,
) -> int:
    """Load a run's train_state.pt into this rank's objects; the step it had reached."""
    st = torch.load(path, map_location=device, weights_only=True)  # a run folder may be untrusted: no pickled code
    # a one-stream file of before the streams: one state, not a list of them
    sampler = st["sampler"] if isinstance(st["sampler"], list) else [st["sampler"]]
    noise = st["noise_rng"] if isinstance(st["noise_rng"], list) else [st["noise_rng"]]
    torch_rng = st["torch_rng"] if isinstance(st["torch_rng"], list) else [st["torch_rng"]]
    total = ranks.world_size * (len(streams))
    if len(sampler) != total:
        world, micro = st.get("world_size", 1), st.get("micro_batches", 1)
        raise DistributedTrainingError(
            f"{path} holds a run of {world} rank(s) x {micro} micro-batch(es) = {len(sampler)} window streams, but this "
            f"run has {ranks.world_size} x {len(streams)} = {total}; resume it with the same --nproc (or a "
            f"[run] micro_batches that keeps ranks x micro_batches = {len(sampler)}), or train into a fresh --out."
        )
    model.load_state_dict(st["model"])
    ema.load_state_dict(st["ema"])
    opt.load_state_dict(st["optimizer"])
    sched.load_state_dict(st["scheduler"])
    for s in streams:
        s.dataset.set_state(sampler[s.index])
        s.noise.set_state(noise[s.index].to("cpu"))
    torch.set_rng_state(torch_rng[ranks.rank if ranks.rank < len(torch_rng) else 0].to("cpu"))
    return int(st["step"])


def _gradient_step(
    objective: nn.Module,
    streams: list[WindowStream],
    model: PlanningModel,
    opt: torch.optim.Optimizer,
    tc: TrainConfig,
    device: torch.device,
    amp_dtype: torch.dtype | None,
) -> tuple[dict[str, torch.Tensor], torch.Tensor, TorchBatch]:
    """Accumulate the gradient of this rank's micro-batches, clip, step AdamW; the mean (detached) terms."""
    opt.zero_grad(set_to_none=True)
    terms: dict[str, torch.Tensor] = {}
    n = len(streams)
    for i, s in enumerate(streams):
        batch = _on_device(next(s.batches), device)
        # DDP all-reduces on the last micro-batch's backward only
        no_sync = getattr(objective, "no_sync", None) if i < n - 1 else None
        with no_sync() if no_sync is not None else contextlib.nullcontext():
            with torch.autocast(device.type, dtype=amp_dtype) if amp_dtype is not None else contextlib.nullcontext():
                parts = objective(batch, s.noise)
            loss = sum(parts.values())
            (loss / n if n > 1 else loss).backward()
        for k, v in parts.items():
            terms[k] = terms[k] + v.detach().float() / n if k in terms else v.detach().float() / n
    grad_norm = torch.nn.utils.clip_grad_norm_(model.parameters(), tc.grad_clip if tc.grad_clip > 0 else float("inf"))
    opt.step()
    return terms, grad_norm.detach(), batch


def _out_of_time(started: float, run: RunOptions, ranks: Ranks, device: torch.device, step: int) -> bool:
    """Whether the `max_minutes` budget is spent; ranks agree on it at logging steps (one collective)."""
    if run.max_minutes <= 0:
        return False
    late = time.perf_counter() - started > 60 * run.max_minutes
    if not ranks.distributed:
        return late
    if step % run.log_every:
        return False
    flag = torch.tensor([float(late)], device=device)
    dist.all_reduce(flag, op=dist.ReduceOp.MAX)
    return bool(flag.item())


def _mean_over_ranks(values: dict[str, torch.Tensor], ranks: Ranks) -> dict[str, float]:
    """The ranks' mean of each logged value (a collective across ranks), as floats."""
    keys = list(values)
    stacked = torch.stack([values[k].float().reshape(()) for k in keys])
    if ranks.distributed:
        dist.all_reduce(stacked)
        stacked = stacked / ranks.world_size
    return dict(zip(keys, stacked.tolist()))


class _Logger:
    """log.csv (and TensorBoard) rows, written by rank 0 alone."""

    def __init__(self, out: Path, step: int, run: RunOptions, ranks: Ranks) -> None:
        self.path = out / LOG_FILE
        self.active = ranks.is_main
        self.rows = _read_log(self.path, step) if self.active else []
        self.writer = None
        if run.tensorboard and self.active:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self.writer = SummaryWriter(str(out / "tensorboard"))
            except ImportError:
                print("tensorboard is not installed; logging to log.csv only (pip install tensorboard)")

    def write(self, row: dict) -> None:
        if not self.active:
            return
        self.rows.append({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
        _write_log(self.path, self.rows)
        if self.writer is not None:
            for k, v in row.items():
                if k != "step":
                    self.writer.add_scalar(k, v, row["step"])

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
