"""The x0 objective learns to plan real maze windows: overfit on 8, its plans reach the goal in the true maze."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import h5py
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from training_fixtures import minari_session_root, tiny_config  # noqa: F401

from pomdiffuser.batch import to_torch
from pomdiffuser.torch_data import WindowDataset
from pomdiffuser.training.data import load_training_data
from pomdiffuser.training.loop import model_for_data
from pomdp_plan_bench.data.collector import dataset_dir
from pomdp_plan_bench.envs.maze.core import build_tables
from pomdp_plan_bench.envs.maze.generator import MazeLayout

H = 16


def overfit_config(tmp_path, objective: str):
    cfg = tiny_config(tmp_path / objective, kind="null")
    data = dataclasses.replace(cfg.data, horizon=H, stop_at_goal=True, plan_starts="new_goal")
    diffusion = {"num_steps": 50, "objective": objective}
    model = dataclasses.replace(
        cfg.model, diffusion=diffusion, planner_args={"d_model": 64, "num_layers": 2, "num_heads": 4}
    )
    return dataclasses.replace(cfg, data=data, model=model)


def reaches_goal(walls: np.ndarray, start: tuple[int, int], goal: tuple[int, int], actions: np.ndarray) -> bool:
    """Play `actions` from `start` in the maze of `walls`: does the walk stand on `goal` at some step?"""
    size = walls.shape[0]
    layout = MazeLayout(walls=walls, colors=np.zeros((size, size, 3), np.uint8))
    rows = build_tables(layout, 3).next_rows
    cell, target = start[0] * size + start[1], goal[0] * size + goal[1]
    for a in actions:
        cell = rows[cell][int(a)]
        if cell == target:
            return True
    return False


def test_x0_overfits_8_maze_windows_until_every_plan_reaches_its_goal(tmp_path, minari_session_root):
    torch.manual_seed(0)
    cfg = overfit_config(tmp_path, "x0")
    data = load_training_data(cfg.data)
    sampler = WindowDataset(
        data.arrays,
        cfg.data.context_length,
        H,
        8,
        seed=0,
        goal="dataset",
        stop_at_goal=True,
        plan_starts="new_goal",
    ).sampler
    # 8 windows whose expert reaches the goal within the plan (its last step stands on the goal)
    episode, p = sampler.window_starts(256)
    reached_in_plan = ~sampler.gather(episode, p).plan_mask[:, -1]
    episode, p = episode[reached_in_plan][:8], p[reached_in_plan][:8]
    assert len(episode) == 8
    batch = to_torch(sampler.gather(episode, p))
    model = model_for_data(cfg.model, cfg.data, data)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    noise = torch.Generator().manual_seed(1)
    model.train()
    for _ in range(500):
        loss = sum(model.loss_terms(batch, generator=noise).values())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    model.eval()
    plan = model.plan_batch(batch, method="ddim", steps=10, generator=torch.Generator().manual_seed(0))
    with h5py.File(dataset_dir(data.dataset_id) / "data" / "main_data.hdf5", "r") as f:
        reached = []
        for i, (e, q) in enumerate(zip(episode.tolist(), p.tolist())):
            st = f[f"episode_{e}/infos/state"]
            walls, agent, goal = st["walls"][q], st["agent"][q], st["goal"][q]
            reached.append(reaches_goal(walls, tuple(agent), tuple(goal), plan.actions[i].numpy()))
    assert sum(reached) == 8, f"{sum(reached)}/8 plans reach their goal in the true maze"
