"""Diagnostic: how well does the CPU-scale maze planner plan when its memory holds the true map?

This script separates the two halves of the maze problem, reading the map and planning with it. It trains the Transformer-memory POMDiffuser of
`memorymaze2d-9x9-tf-odometry-cpu.toml` without its odometry (same windows, planner, inverse dynamics, optimizer, schedule and
EMA) on an *oracle belief* in place of the burn-in context: 81 memory tokens, one per maze cell,
each holding the cell's wall flag and color, whether the agent and the goal are there and its 2-D
coordinates, absolute and relative to the agent and to the goal (from the dataset's hidden state,
`infos/state`). It then scores the model on the test
split exactly as `pomdp-bench score` does (same episodes, same harness; the agent reads the map
through the harness's privileged channel, which only this diagnostic uses).

`--positions odometry` orders the tokens along a walk over every cell that ends on the agent and
hands the memory the walk's moves, so the Transformer memory's `odometry` gives each token its exact
offset from the agent; `--tokens views` (with it) makes each cell's token the 3x3 view seen from
that cell, the stuff plans are made of.

* If the oracle-belief planner scores well, the planner and inverse dynamics can turn a known map
  into plans at this budget, and what is missing is a memory that learns the map from the context.
* If it scores like the null Diffuser, the planner itself cannot yet plan at this budget.

    MINARI_DATASETS_PATH=... python experiments/oracle_belief.py --steps 2000 --episodes 500 \
        --paired null-500.json --out oracle-belief-500.json

Prints the training time, Return ± standard error, successes, and (with --paired) the difference
to another score file of the same episodes. Needs the 9x9 train card built (`pomdp-bench collect
memorymaze2d-9x9`).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium
import h5py
import numpy as np
import torch

from pomdiffuser.agent import PomdiffuserAgent
from pomdiffuser.batch import to_torch
from pomdiffuser.torch_data import WindowDataset
from pomdiffuser.training.config import read_config
from pomdiffuser.training.data import ObsLayout, load_training_data
from pomdiffuser.training.loop import BETAS, MIN_LR_RATIO, WEIGHT_DECAY, ema_update, lr_factor, model_for_data
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.data.collector import dataset_dir
from pomdp_plan_bench.envs.maze.core import build_tables
from pomdp_plan_bench.envs.maze.generator import MazeLayout
from pomdp_plan_bench.fileio import atomic_write_text
from pomdp_plan_bench.scoring.harness import make_task_spec, run_episode, scoring_env_kwargs
from pomdp_plan_bench.scoring.loading import LoadedAgent
from pomdp_plan_bench.scoring.protocol import Plan, Privileged
from pomdp_plan_bench.scoring.results import MetricSummary
from pomdp_plan_bench.scoring.tasks import task_for

CONFIG = Path(__file__).resolve().parents[1] / "baselines" / "configs" / "memorymaze2d-9x9-tf-odometry-cpu.toml"
ENV_ID = "MemoryMaze2D-9x9-v2"


def oracle_context(
    walls: np.ndarray, colors: np.ndarray, agent: np.ndarray, goal: np.ndarray, layout: ObsLayout
) -> np.ndarray:
    """(B, S, S) walls, (B, S, S, 3) colors, (B, 2) agent and goal cells -> (B, S*S, D) pseudo-observations.

    Each cell becomes one context step whose first 12 `view` columns hold [wall, r, g, b, agent here,
    goal here, row, col, row and col offset from the agent, row and col offset from the goal], all on
    the 0..255 scale of the views (the model's normalizer then treats them as views). The 2-D
    coordinates spare the planner learning the grid's geometry from 1-D token positions.
    """
    b, s = walls.shape[:2]
    rows, cols = np.divmod(np.arange(s * s), s)
    scale = 255.0 / max(s - 1, 1)
    feats = np.zeros((b, s * s, 12), np.float32)
    feats[..., 0] = walls.reshape(b, -1) * 255.0
    feats[..., 1:4] = colors.reshape(b, -1, 3)
    feats[..., 4] = ((rows[None] == agent[:, :1]) & (cols[None] == agent[:, 1:])) * 255.0
    feats[..., 5] = ((rows[None] == goal[:, :1]) & (cols[None] == goal[:, 1:])) * 255.0
    feats[..., 6] = rows[None] * scale
    feats[..., 7] = cols[None] * scale
    feats[..., 8] = (rows[None] - agent[:, :1]) * scale
    feats[..., 9] = (cols[None] - agent[:, 1:]) * scale
    feats[..., 10] = (rows[None] - goal[:, :1]) * scale
    feats[..., 11] = (cols[None] - goal[:, 1:]) * scale
    out = np.zeros((b, s * s, layout.obs_dim), np.float32)
    out[..., layout.columns("view")[:12]] = feats
    return out


def oracle_walk(agent: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(B, 2) agent cells -> a walk over the whole grid that ends on the agent, for `--positions odometry`.

    The walk visits every cell row by row (a snake), then goes up and left to the agent, one cell a
    move, walls or not: a fake context whose dead-reckoned positions (the Transformer memory's
    `odometry`) are then each cell's exact offset from the agent. Returns, left-padded to the
    longest walk, the cell of each step before the agent's (B, T), the move taken there (B, T) and
    the mask of real steps (B, T).
    """
    snake = [r * size + (c if r % 2 == 0 else size - 1 - c) for r in range(size) for c in range(size)]
    end_r, end_c = divmod(snake[-1], size)
    longest = len(snake) - 1 + end_r + end_c
    b = len(agent)
    cells, moves, mask = (
        np.zeros((b, longest), np.int64),
        np.zeros((b, longest), np.int64),
        np.zeros((b, longest), bool),
    )
    for i, (r, c) in enumerate(np.asarray(agent)):
        path = list(snake)
        row, col = end_r, end_c
        while row != r or col != c:  # up (action 0) or down (1), then left (2) or right (3)
            row, col = (
                (row - 1, col)
                if row > r
                else (row + 1, col)
                if row < r
                else (row, col - 1)
                if col > c
                else (row, col + 1)
            )
            path.append(row * size + col)
        steps = np.array(path[:-1])
        delta = np.diff(np.array(path))
        action = np.select([delta == -size, delta == size, delta == -1], [0, 1, 2], default=3)
        n = len(steps)
        cells[i, longest - n :], moves[i, longest - n :], mask[i, longest - n :] = steps, action, True
    return cells, moves, mask


def view_context(walls: np.ndarray, colors: np.ndarray, layout: ObsLayout) -> np.ndarray:
    """(B, S, S) walls, (B, S, S, 3) colors -> (B, S*S, D): each cell's token is the 3x3 view seen from it
    (what a plan step is made of), in the `view` columns."""
    b, s = walls.shape[:2]
    out = np.zeros((b, s * s, layout.obs_dim), np.float32)
    for i in range(b):
        views = build_tables(MazeLayout(walls=walls[i], colors=colors[i]), 3).views  # (S*S, 3, 3, 3)
        out[i][:, layout.columns("view")] = views.reshape(s * s, -1)
    return out


def odometry_context(
    walls: np.ndarray, colors: np.ndarray, agent: np.ndarray, goal: np.ndarray, layout: ObsLayout, views: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The map tokens of `oracle_context` (or, with `views`, of `view_context`) in the order of
    `oracle_walk`: (B, T, D), moves (B, T), mask (B, T)."""
    feats = view_context(walls, colors, layout) if views else oracle_context(walls, colors, agent, goal, layout)
    cells, moves, mask = oracle_walk(agent, walls.shape[1])
    obs = np.take_along_axis(feats, cells[..., None], axis=1) * mask[..., None]
    return obs.astype(np.float32), moves, mask


def load_states(dataset_id: str, episodes: int) -> dict[str, Any]:
    """Per episode: agent and goal cells at every step, the map's walls and colors (from infos/state)."""
    path = dataset_dir(dataset_id) / "data" / "main_data.hdf5"
    agent, goal, walls, colors = [], [], [], []
    with h5py.File(path, "r") as f:
        for i in range(episodes):
            st = f[f"episode_{i}/infos/state"]
            agent.append(st["agent"][()])
            goal.append(st["goal"][()])
            walls.append(st["walls"][0])
            colors.append(st["colors"][0])
    return {"agent": agent, "goal": goal, "walls": np.stack(walls), "colors": np.stack(colors)}


class OracleBeliefAgent(PomdiffuserAgent):
    """Plans from the true map (privileged state) in place of the burn-in context."""

    odometry = False  # True: the map tokens in walk order, with the walk's moves (`--positions odometry`)
    views = False  # True: each cell's token is the view seen from it (`--tokens views`)

    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        raise RuntimeError("the oracle-belief agent plans from the privileged state only")

    def plan_privileged(self, context: Context, observation: Any, goal: Any | None, privileged: Privileged) -> Plan:
        st = privileged.state
        args = (
            np.asarray(st["walls"])[None],
            np.asarray(st["colors"])[None],
            np.asarray(st["agent"])[None],
            np.asarray(st["goal"])[None],
            self.layout,
        )
        if self.odometry:
            obs, moves, mask = (x[0] for x in odometry_context(*args, views=self.views))
            cells, actions = obs[mask], moves[mask]
        else:
            cells = oracle_context(*args)[0]
            actions = np.zeros(len(cells), np.int64)
        fake = Context(observations=self.layout.unflatten(cells.astype(np.float64)), actions=actions)
        return super().plan(fake, observation, goal)


def train_oracle(
    steps: int, seed: int, planner: dict[str, int], odometry: bool = False, views: bool = False
) -> tuple[torch.nn.Module, Any, float, float]:
    config = read_config(CONFIG)
    cfg = dataclasses.replace(
        config.experiment, train=dataclasses.replace(config.experiment.train, steps=steps, seed=seed)
    )
    if planner:  # a larger denoiser than the config's (e.g. d_model, num_layers)
        cfg = dataclasses.replace(
            cfg, model=dataclasses.replace(cfg.model, planner_args={**cfg.model.planner_args, **planner})
        )
    tc = cfg.train
    torch.set_num_threads(max(config.run.torch_threads, 1))
    torch.manual_seed(tc.seed)
    np.random.seed(tc.seed)
    data = load_training_data(cfg.data, build=config.run.build)
    states = load_states(data.dataset_id, data.arrays.num_episodes)
    size = states["walls"].shape[1]
    # the config's memory without its odometry: the map tokens carry coordinates (or `odometry` below)
    config_memory = {k: v for k, v in cfg.model.memory_args.items() if k != "odometry"}
    memory_args = {**config_memory, "max_len": size * size + 1, "causal": False}
    if odometry:  # the walk's moves give every token its offset from the agent
        memory_args.update(
            max_len=oracle_walk(np.zeros((1, 2), np.int64), size)[0].shape[1] + 1,
            odometry=[[-1, 0], [1, 0], [0, -1], [0, 1]],
        )
    model_cfg = dataclasses.replace(cfg.model, memory_args=memory_args)
    model = model_for_data(model_cfg, cfg.data, data)
    ema = copy.deepcopy(model).requires_grad_(False)
    opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, betas=BETAS, weight_decay=WEIGHT_DECAY)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, tc.warmup_steps, tc.steps, MIN_LR_RATIO))
    sampler = WindowDataset(
        data.arrays,
        cfg.data.context_length,
        cfg.data.horizon,
        tc.batch_size,
        seed=tc.seed,
        goal=cfg.data.goal,
        min_context=cfg.data.min_context,
        stop_at_goal=cfg.data.stop_at_goal,
        plan_starts=cfg.data.plan_starts,
    ).sampler
    noise = torch.Generator().manual_seed(tc.seed + 1)
    checked = False
    t0 = time.perf_counter()
    loss = float("nan")
    for step in range(tc.steps):
        episode, p = sampler.window_starts(tc.batch_size)
        wb = sampler.gather(episode, p)
        agent = np.stack([states["agent"][e][q] for e, q in zip(episode, p)])
        goal = np.stack([states["goal"][e][q] for e, q in zip(episode, p)])
        cells = oracle_context(states["walls"][episode], states["colors"][episode], agent, goal, data.layout)
        if not checked:  # the states line up with the windows: the walls around the agent are the view's
            view = wb.plan_obs[:, 0, data.layout.columns("view")].reshape(-1, 3, 3, 3).sum(-1) > 0
            around = np.stack([states["walls"][e, r - 1 : r + 2, c - 1 : c + 2] for e, (r, c) in zip(episode, agent)])
            assert (view == around).all() and not states["walls"][episode, goal[:, 0], goal[:, 1]].any()
            checked = True
        if odometry:
            cells, moves, mask = odometry_context(
                states["walls"][episode], states["colors"][episode], agent, goal, data.layout, views=views
            )
        else:
            n = cells.shape[1]
            moves, mask = np.zeros((len(episode), n), np.int64), np.ones((len(episode), n), bool)
        wb = dataclasses.replace(wb, context_obs=cells, context_actions=moves, mask=mask)
        batch = to_torch(wb)
        terms = model.loss_terms(batch, generator=noise)
        total = sum(terms.values())
        opt.zero_grad(set_to_none=True)
        total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), tc.grad_clip if tc.grad_clip > 0 else float("inf"))
        opt.step()
        sched.step()
        ema_update(ema, model, tc.ema_decay)
        loss = float(terms["diffusion"].detach())
        if (step + 1) % 250 == 0:
            print(
                f"step {step + 1}/{tc.steps}: diffusion loss {loss:.4f} ({time.perf_counter() - t0:.0f} s)", flush=True
            )
    return ema.eval(), (cfg, data.layout), time.perf_counter() - t0, loss


def score_oracle(
    model: torch.nn.Module, cfg: Any, layout: ObsLayout, episodes: int, odometry: bool = False, views: bool = False
) -> list[dict]:
    task = make_task_spec(ENV_ID)
    protocol = task_for(ENV_ID)
    kwargs = scoring_env_kwargs(privileged=True)
    env = gymnasium.make(ENV_ID, **kwargs)
    agent = OracleBeliefAgent(model, layout, model.config.memory.max_len - 1, cfg.plan, horizon=task.horizon)
    agent.odometry, agent.views = odometry, views
    loaded = LoadedAgent(name="oracle-belief", agent=agent, privileged=True)
    records = []
    try:
        for i in range(episodes):  # episode i: reset(seed=i), as `pomdp-bench score` plays them
            rec = run_episode(
                env, loaded, task, protocol, index=i, env_seed=i, run_seed=0, replan_every=None, env_kwargs=kwargs
            )
            if rec.status != "ok":
                raise RuntimeError(f"episode {i} failed: {rec.reason}")
            records.append({"seed": i, "metrics": rec.metrics, "steps": rec.steps})
    finally:
        env.close()
    return records


def mean_se(x: list[float]) -> tuple[float, float]:
    s = MetricSummary.of(x)
    return s.mean, s.stderr


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--planner-width", type=int, help="denoiser d_model (default: the config's 64)")
    ap.add_argument("--planner-layers", type=int, help="denoiser layers (default: the config's 2)")
    ap.add_argument(
        "--positions",
        choices=["features", "odometry"],
        default="features",
        help="cell coordinates as token features (default), or the tokens in a walk order read by the "
        "Transformer memory's odometry (sinusoidal offsets from the agent)",
    )
    ap.add_argument(
        "--tokens",
        choices=["cells", "views"],
        default="cells",
        help="a cell's token holds its features (default), or the 3x3 view seen from it (needs --positions odometry)",
    )
    ap.add_argument("--paired", action="append", default=[], help="a score JSON of the same episodes to compare with")
    ap.add_argument("--out", help="write the per-episode results here (JSON)")
    args = ap.parse_args()
    planner = {k: v for k, v in (("d_model", args.planner_width), ("num_layers", args.planner_layers)) if v is not None}
    odometry, views = args.positions == "odometry", args.tokens == "views"
    if views and not odometry:
        raise SystemExit("--tokens views needs --positions odometry (a view token has no coordinate features).")
    model, (cfg, layout), seconds, loss = train_oracle(args.steps, args.seed, planner, odometry, views)
    records = score_oracle(model, cfg, layout, args.episodes, odometry, views)
    returns = [r["metrics"]["return"] for r in records]
    m, se = mean_se(returns)
    steps = [r["steps"] for r in records]
    print(
        f"oracle-belief planner ({args.steps} steps, seed {args.seed}, positions {args.positions}, tokens {args.tokens}, planner {cfg.model.planner_args}): trained in {seconds:.0f} s, final diffusion loss {loss:.4f}"
    )
    print(
        f"Return over {len(returns)} episodes: {m:.4f} ± {se:.4f}; successes {sum(r == 1.0 for r in returns)}; "
        f"mean steps played {sum(steps) / len(steps):.2f}"
    )
    for path in args.paired:
        other = {e["seed"]: e["metrics"]["return"] for e in json.loads(Path(path).read_text())["episodes"]}
        diff = [r - other[s] for r, s in zip(returns, (r["seed"] for r in records)) if s in other]
        dm, dse = mean_se(diff)
        print(f"  − {path}: {dm:+.4f} ± {dse:.4f} (paired over {len(diff)} episodes)")
    if args.out:
        atomic_write_text(
            args.out,
            json.dumps(
                {
                    "steps": args.steps,
                    "seed": args.seed,
                    "train_seconds": seconds,
                    "final_diffusion_loss": loss,
                    "episodes": records,
                },
                indent=1,
            ),
        )


if __name__ == "__main__":
    sys.exit(main())
