"""Best-of-N planning: plans are checked against the agent's own context, and the least risky one is played."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from training_fixtures import minari_session_root, tiny_config, tiny_run  # noqa: F401

from pomdiffuser import plan_selection as sel
from pomdiffuser.agent import load
from pomdiffuser.selection_config import SelectionConfig
from pomdiffuser.training import train
from pomdiffuser.training.config import config_from_mapping
from pomdp_plan_bench.errors import InvalidTrainConfig
from pomdp_plan_bench.scoring.harness import make_task_spec

MOVES = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]], dtype=float)  # up, down, left, right


def test_positions_are_dead_reckoned_from_the_present():
    # context: obs 0 -right-> obs 1 -down-> obs 2 -down-> present
    np.testing.assert_array_equal(
        sel.positions_before_present(np.array([3, 1, 1]), MOVES), [[-2, -1], [-2, 0], [-1, 0]]
    )
    # a plan's action k leads from step k to k+1; the last action leads nowhere
    np.testing.assert_array_equal(
        sel.plan_positions(np.array([[0, 3, 2, 1]]), MOVES)[0], [[0, 0], [-1, 0], [-1, 1], [-1, 0]]
    )


def test_the_plan_the_context_confirms_wins():
    # a corridor seen at (0, 1), (0, 2) and the goal view at (0, 3); nothing seen upwards
    a, b, goal = np.full(2, 1.0), np.full(2, 2.0), np.full(2, 9.0)
    seen = sel.seen_at(np.stack([a, b, goal]), np.array([[0, 1], [0, 2], [0, 3]]))
    right = np.stack([a * 0, a, b, goal])  # walks the seen corridor to the goal
    up = np.stack([a * 0, a * 5, a * 6, goal])  # invents a route through unseen cells
    wrong = np.stack([a * 0, b, b, goal])  # right, but the planned view at (0, 1) contradicts what was seen
    plans = np.stack([up, wrong, right])
    positions = np.stack(
        [
            sel.plan_positions(np.array([[0, 0, 0, 0]]), MOVES)[0],
            sel.plan_positions(np.array([[3, 3, 3, 3]]), MOVES)[0],
            sel.plan_positions(np.array([[3, 3, 3, 3]]), MOVES)[0],
        ]
    )
    checks = sel.check_plans(plans, positions, seen, goal, np.array([0, 1]), tolerance=0.5)
    assert [(c.contradictions, c.unverified, c.reaches_goal, c.steps_to_goal) for c in checks] == [
        (0, 3, True, 3),
        (1, 0, True, 3),
        (0, 0, True, 3),
    ]
    assert sel.best_plan(checks) == 2
    # a plan that never reaches the goal loses to one that does, however safe
    pacing = sel.plan_positions(np.array([[0, 1, 0, 1]]), MOVES)  # up and down beside the start
    stay = sel.check_plans(np.stack([np.stack([a * 0, a, a * 0, a])]), pacing, seen, goal, np.array([0, 1]), 0.5)[0]
    assert not stay.reaches_goal and sel.best_plan([stay, dataclasses.replace(checks[0], index=1)]) == 1
    # ties keep the sample order, so one sample is plain sampling
    assert sel.best_plan([dataclasses.replace(checks[2], index=i) for i in (0, 1)]) == 0


def test_plan_settings_are_validated():
    with pytest.raises(InvalidTrainConfig, match="odometry"):
        SelectionConfig(samples=4, select="consistent")
    with pytest.raises(InvalidTrainConfig, match="select"):
        SelectionConfig(select="best")
    with pytest.raises(InvalidTrainConfig, match="samples"):
        SelectionConfig(samples=0)
    with pytest.raises(InvalidTrainConfig, match="tolerance"):
        SelectionConfig(tolerance=0.0)
    with pytest.raises(InvalidTrainConfig, match=r"\[plan\] has no key 'samples': it is a key of \[plan.selection\]"):
        config_from_mapping(
            {"name": "x", "data": {"dataset": "d", "context_length": 4, "horizon": 4}, "plan": {"samples": 4}}
        )


def test_an_agent_plays_the_best_of_n_and_stays_seeded(tmp_path, minari_session_root):
    checkpoint = train(tiny_config(tmp_path / "run", steps=3), tiny_run(tmp_path / "run"), progress=False).checkpoint
    task = make_task_spec("MemoryMaze2D-9x9-v2")
    agent = load(task, checkpoint, seed=0)
    env = gymnasium.make("MemoryMaze2D-9x9-v2", split="validation", mode="plan")
    obs, info = env.reset(seed=1)
    agent.selection = dataclasses.replace(
        agent.selection, samples=6, select="consistent", odometry=tuple(map(tuple, MOVES))
    )
    agent.reset(5)
    plan = agent.plan(info["context"], obs, obs["goal"])
    agent.reset(5)
    again = agent.plan(info["context"], obs, obs["goal"])
    np.testing.assert_array_equal(plan.actions, again.actions)
    # the kept plan is one of the N samples the same seed draws
    agent.selection = dataclasses.replace(agent.selection, select="first")
    agent.reset(5)
    sampled = agent.sample_plans(agent.inputs(info["context"], obs, obs["goal"]))
    assert any(np.array_equal(plan.actions, a[: len(plan.actions)]) for a in sampled.actions.numpy())
    env.close()


def test_odometry_that_does_not_fit_the_actions_is_refused(tmp_path, minari_session_root):
    from pomdiffuser.agent import PomdiffuserAgent
    from pomdp_plan_bench.errors import AgentError

    checkpoint = train(tiny_config(tmp_path / "run", steps=2), tiny_run(tmp_path / "run"), progress=False).checkpoint
    agent = load(make_task_spec("MemoryMaze2D-9x9-v2"), checkpoint, seed=0)
    choice = SelectionConfig(samples=4, select="consistent", odometry=((1.0, 0.0), (0.0, 1.0)))
    bad = dataclasses.replace(agent.sampling, selection=choice)
    with pytest.raises(AgentError, match="one odometry row per discrete action"):
        PomdiffuserAgent(agent.model, agent.layout, agent.L, bad)
