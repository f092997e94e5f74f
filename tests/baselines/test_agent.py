"""A training checkpoint loads as a scoring agent; a model overfit on one maze plans paths that reach the goal."""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from training_fixtures import minari_session_root, tiny_config, tiny_run  # noqa: F401

from pomdiffuser.agent import load
from pomdiffuser.batch import to_torch
from pomdiffuser.torch_data import WindowDataset
from pomdiffuser.training import build_model, load_training_data, train
from pomdiffuser.training.data import MIN_STD
from pomdp_plan_bench.errors import AgentError, InvalidModelConfig
from pomdp_plan_bench.scoring.harness import make_task_spec
from pomdp_plan_bench.scoring.loading import load_agent

ENV = "MemoryMaze2D-9x9-v2"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, minari_session_root):
    out = tmp_path_factory.mktemp("agent-run")
    return train(tiny_config(out, steps=3), tiny_run(out), progress=False).checkpoint


def test_checkpoint_loads_as_an_agent_and_plans_the_right_shapes(checkpoint):
    task = make_task_spec(ENV)
    loaded = load_agent("pomdiffuser.agent:load", task, checkpoint, seed=0)
    env = gymnasium.make(ENV, split="test")
    obs, info = env.reset(seed=3)
    agent = loaded.agent
    agent.reset(7)
    plan = agent.plan(info["context"], obs, obs["goal"])
    h = 8  # the tiny config's horizon (shorter than the env's 64)
    assert plan.actions.shape == (h,) and plan.actions.dtype == np.int64
    assert set(np.unique(plan.actions)) <= {0, 1, 2, 3}
    assert plan.observations["view"].shape == (h, 3, 3, 3) and plan.observations["goal"].shape == (h, 3, 3, 3)
    assert plan.observations["view"].min() >= 0 and plan.observations["view"].max() <= 255
    agent.reset(7)  # plans are seeded per episode
    again = agent.plan(info["context"], obs, obs["goal"])
    np.testing.assert_array_equal(plan.actions, again.actions)
    np.testing.assert_array_equal(plan.observations["view"], again.observations["view"])
    env.close()


def test_missing_or_foreign_checkpoint_is_an_agent_error(tmp_path, checkpoint):
    task = make_task_spec(ENV)
    with pytest.raises(AgentError, match="--checkpoint"):
        load(task, None, 0)
    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": {}}, foreign)
    with pytest.raises(AgentError, match="pomdp-bench train"):
        load(task, foreign, 0)
    with pytest.raises(AgentError, match="does not exist"):
        load(task, tmp_path / "missing.pt", 0)


def _reaching_window(sampler, horizon: int, layout) -> tuple[int, int, int]:
    """(episode, plan start, k): a window whose expert plan reaches its goal at plan step 4 <= k <= 6."""
    view = layout.columns("view")
    for episode in range(sampler.arrays.num_episodes):
        for p in range(sampler.L, int(sampler.arrays.lengths[episode]) - horizon):
            wb = sampler.gather(np.array([episode]), np.array([p]))
            hits = np.nonzero((wb.plan_obs[0][:, view] == wb.goal[0]).all(axis=1))[0]
            if len(hits) and 4 <= hits[0] <= 6:
                return episode, p, int(hits[0])
    raise AssertionError("no window of the tiny dataset reaches its goal within the horizon")


def test_a_model_overfit_on_one_window_plans_a_path_that_reaches_the_goal(tmp_path, minari_session_root):
    torch.manual_seed(0)
    # The denoiser must be wider than the 54-dim plan step, or it cannot even represent the noise.
    cfg = tiny_config(tmp_path, kind="null").with_overrides(
        data={"horizon": 8, "context_length": 4},
        model={"planner_args": {"d_model": 64, "num_layers": 1, "num_heads": 4}, "diffusion": {"num_steps": 20}},
    )
    data = load_training_data(cfg.data)
    ds = WindowDataset(data.arrays, 4, 8, 1, seed=0, goal="dataset")
    episode, p, k = _reaching_window(ds.sampler, 8, data.layout)
    batch = ds.sampler.gather(np.full(8, episode), np.full(8, p))
    model = build_model(
        cfg.model, data.layout.obs_dim, data.action, data.layout.goal_dim, 8, static_columns=data.layout.static_columns
    )
    model.set_normalizer(torch.from_numpy(data.obs_mean), torch.from_numpy(data.obs_std), min_std=MIN_STD)
    model.set_goal_normalizer(*(torch.from_numpy(a) for a in data.goal_stats()))
    tb = to_torch(batch)
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3)
    for _ in range(800):
        loss = model.loss(tb)
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    # Eight plans (raw goal: the model normalizes it); one draw alone passed by luck before the goal
    # view was copied instead of diffused (then 0-2 of 8 plans reached the goal, now 6-7 of 8; measured).
    plan = model.plan_batch(tb, method="ddpm", generator=torch.Generator().manual_seed(0))
    goal_view = data.layout.columns("goal")
    torch.testing.assert_close(
        plan.obs[:, :, goal_view], tb.plan_obs[:, :1, goal_view].expand(-1, 8, -1), atol=1e-3, rtol=0
    )
    card = data.card
    reached = []
    for i in range(len(plan.actions)):
        # Replay the episode up to the plan start in a twin of the collection env, then play the plan.
        env = gymnasium.make(card.env_id, **{**card.env_kwargs, "mode": "explore"})
        env.reset(seed=card.episode_seed(episode))
        for a in data.arrays.actions[data.arrays.act_offsets[episode] :][:p]:
            env.step(int(a))
        rewards = [env.step(int(a))[1] for a in plan.actions[i, :k].numpy()]
        env.close()
        reached.append(rewards[-1] == 1.0)
    assert sum(reached) >= 5, f"{sum(reached)} of 8 plans reach the goal at step {k}: {plan.actions[:, :k].tolist()}"


def test_a_checkpoint_without_the_goal_statistics_in_its_weights_is_refused(tmp_path, checkpoint):
    # the model normalizes its goal with buffers of its own state_dict, which `train` always writes
    blob = torch.load(checkpoint, weights_only=True)
    assert blob["state_dict"]["goal_std"].shape == (27,) and (blob["state_dict"]["goal_std"] != 1).any()
    old = {**blob, "state_dict": {k: v for k, v in blob["state_dict"].items() if k not in ("goal_mean", "goal_std")}}
    torch.save(old, tmp_path / "old.pt")
    with pytest.raises(InvalidModelConfig, match=r"old.pt: .*missing goal_mean, goal_std.*train the model again"):
        load(make_task_spec(ENV), tmp_path / "old.pt", 0)
