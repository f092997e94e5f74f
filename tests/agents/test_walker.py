import gymnasium
import numpy as np
import pytest

from pomdp_plan_bench.agents.walker import REVERSE, MazeWalker
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.experts.maze_bfs import ACTION_DELTAS
from pomdp_plan_bench.scoring.harness import ScoreConfig, score

MAZE = "MemoryMaze2D-9x9-v2"


@pytest.fixture(autouse=True)
def _no_cards(tmp_path, monkeypatch):
    monkeypatch.setenv("POMDP_BENCH_CARDS", str(tmp_path / "cards"))


def _walk(seed: int, agent_seed: int) -> tuple[list[int], list[dict]]:
    """One closed-loop episode, the context grown by every step as the harness grows it."""
    env = gymnasium.make(MAZE, split="test", mode="plan", expose_state=True)
    obs, info = env.reset(seed=seed)
    context, states = info["context"], [info["state"]]
    agent = MazeWalker(0)
    agent.reset(agent_seed)
    views, actions = [context.observations["view"]], [context.actions]
    done = False
    while not done:
        ctx = Context(observations={"view": np.concatenate(views)}, actions=np.concatenate(actions))
        action = int(agent.plan(ctx, obs, obs["goal"]).actions[0])
        views.append(obs["view"][None])
        actions.append(np.array([action]))
        obs, _, terminated, truncated, info = env.step(action)
        states.append(info["state"])
        done = terminated or truncated
    return [int(a) for a in np.concatenate(actions[1:])], states


def _floor_moves(state: dict) -> list[int]:
    r, c = state["agent"]
    return [a for a, (dr, dc) in enumerate(ACTION_DELTAS) if not state["walls"][r + dr, c + dc]]


def test_walker_never_hits_a_wall_and_turns_back_only_at_dead_ends():
    reversals = 0
    for seed in range(6):
        actions, states = _walk(seed, agent_seed=seed)
        for k, action in enumerate(actions):
            moves = _floor_moves(states[k])
            assert action in moves, f"episode {seed} step {k}: action {action} walks into a wall"
            if k > 0 and action == REVERSE[actions[k - 1]]:
                assert moves == [action], f"episode {seed} step {k}: turned back with {moves} open"
                reversals += 1
        assert len(actions) == 64 or states[-1]["agent"].tolist() == states[-1]["goal"].tolist()
    assert reversals > 0  # the dead-end rule was exercised


def test_walker_is_deterministic_under_its_seed():
    assert _walk(3, agent_seed=7)[0] == _walk(3, agent_seed=7)[0]
    assert _walk(3, agent_seed=7)[0] != _walk(3, agent_seed=8)[0]


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_walker_scores_closed_loop_and_stops_open_loop():
    closed = score(ScoreConfig(env_id=MAZE, agent="walker", episodes=6, replan_every=1))
    assert closed.failed == 0 and "maze_mse" not in closed.metrics
    for e in closed.episodes:
        assert e.metrics["success"] == 1.0 or e.steps == 64
    assert closed.metrics["success"].mean > 0
    again = score(ScoreConfig(env_id=MAZE, agent="walker", episodes=6, replan_every=1))
    assert [e.metrics for e in again.episodes] == [e.metrics for e in closed.episodes]
    opened = score(ScoreConfig(env_id=MAZE, agent="walker", episodes=3))
    assert [e.steps for e in opened.episodes] == [1, 1, 1]  # one step, then the plan runs out
