"""Can an SMNIST config's model tell 8 training pairs apart? Overfit one fixed batch, then compare plans.

    python experiments/smnist_overfit.py baselines/configs/smnist-1.5k-tf-carry-cpu.toml --steps 300

It trains the config's model on the first 8 pairs of the mini SMNIST card (one fixed batch, the
config's optimizer learning rate, one thread) and every `--every` steps samples one plan per pair
with the config's sampler. It prints the MSE of each pair's emitted pixels (the plan's actions) to
its own target and to the other seven targets, and how many plans are nearest their own target. A
model whose memory reaches the planner gets 8/8 with own << other; one whose planner ignores the
memory draws the same image for every pair (own = other, 1/8 by ties).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch

from pomdiffuser.batch import to_torch
from pomdiffuser.torch_data import WindowDataset
from pomdiffuser.training.config import load_config
from pomdiffuser.training.data import load_training_data
from pomdiffuser.training.loop import model_for_data

PAIRS = 8


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("config")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--every", type=int, default=50)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = load_config(args.config)
    data_cfg = dataclasses.replace(cfg.data, dataset="smnist-1.5k-mini")
    data = load_training_data(data_cfg)
    sampler = WindowDataset(
        data.arrays,
        data_cfg.context_length,
        data_cfg.horizon,
        PAIRS,
        seed=0,
        goal="none",
        min_context=data_cfg.min_context,
    ).sampler
    batch = to_torch(sampler.gather(np.arange(PAIRS), np.full(PAIRS, data_cfg.context_length)))
    model = model_for_data(cfg.model, data_cfg, data)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.train.lr)
    noise = torch.Generator().manual_seed(1)
    targets = batch.plan_actions.reshape(PAIRS, -1).numpy()
    start = time.perf_counter()
    for step in range(1, args.steps + 1):
        model.train()
        loss = sum(model.loss_terms(batch, generator=noise).values())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if step % args.every:
            continue
        model.eval()
        plan = model.plan_batch(
            batch, method=cfg.plan.method, steps=cfg.plan.steps, generator=torch.Generator().manual_seed(0)
        )
        drawn = plan.actions.reshape(PAIRS, -1).numpy()
        mse = ((drawn[:, None] - targets[None]) ** 2).mean(-1)  # (plan i, target j)
        own, other = np.diag(mse).mean(), mse[~np.eye(PAIRS, dtype=bool)].mean()
        nearest = int((mse.argmin(1) == np.arange(PAIRS)).sum())
        print(
            f"step {step}: loss {loss.item():.4f}, MSE to own target {own:.4f}, to the others {other:.4f}, "
            f"nearest its own {nearest}/{PAIRS} ({time.perf_counter() - start:.0f} s)",
            flush=True,
        )


if __name__ == "__main__":
    main()
