import numpy as np
import pytest

from pomdp_plan_bench.envs.maze.task import MazeTask
from pomdp_plan_bench.envs.smnist.task import SMNISTTask
from pomdp_plan_bench.errors import InvalidEnvArgument
from pomdp_plan_bench.scoring.protocol import Plan
from pomdp_plan_bench.scoring.tasks import EpisodeTrace, task_for


def _trace(views, plans, rewards, distance, exhausted=False, horizon=0, terminated=False):
    obs = [{"view": v, "goal": v} for v in views]
    return EpisodeTrace(
        env_id="MemoryMaze2D-9x9-v2",
        env_kwargs={},
        seed=0,
        observations=obs,
        actions=[0] * len(views),
        rewards=rewards,
        reset_info={},
        final_info={"distance": distance},
        final_observation=obs[-1],
        plan_exhausted=exhausted,
        plans=plans,
        horizon=horizon,
        terminated=terminated,
    )


def test_maze_return_eq12_when_the_plan_runs_out():
    task = MazeTask(9)
    views = [np.zeros((3, 3, 3), np.uint8)] * 2
    out = task.episode_metrics(_trace(views, [(0, Plan(np.zeros(2, np.int64)))], [0.0, 0.0], 6, exhausted=True))
    assert out == {"distance": 6.0, "return": pytest.approx((18 - 6) / 18), "success": 0.0}
    assert "maze_mse" not in out  # no predicted observations, no Maze MSE
    # The env ended it (goal): the env's reward counts.
    assert task.episode_metrics(_trace(views, [(0, Plan(np.zeros(2, np.int64)))], [0.0, 1.0], 0))["return"] == 1.0


def test_maze_success_is_ending_on_the_goal():
    task = MazeTask(9)
    views = [np.zeros((3, 3, 3), np.uint8)] * 2
    plans = [(0, Plan(np.zeros(2, np.int64)))]
    goal = task.episode_metrics(_trace(views, plans, [0.0, 1.0], 0))
    wall = task.episode_metrics(_trace(views, plans, [0.0, 16 / 18], 2))  # the env ended it off the goal
    assert (goal["success"], wall["success"]) == (1.0, 0.0)
    # Distance is 0 at the goal, so Return is 1 - Distance / (2 size) on every episode.
    for out in (goal, wall):
        assert out["return"] == pytest.approx(1 - out["distance"] / 18)


def test_maze_mse_uses_only_the_steps_each_plan_played():
    task = MazeTask(9)
    white = np.full((3, 3, 3), 255, np.uint8)
    black = np.zeros((3, 3, 3), np.uint8)
    views = [white, white, black]
    # Plan A (played steps 0-1) predicts white, white, then a wrong black that a re-plan cut off;
    # plan B (step 2) predicts white where black was seen: 1 error of 1.0 over 3 steps.
    a = Plan(np.zeros(3, np.int64), {"view": np.stack([white, white, black])})
    b = Plan(np.zeros(1, np.int64), {"view": white[None]})
    out = task.episode_metrics(_trace(views, [(0, a), (2, b)], [0.0] * 3, 4))
    assert out["maze_mse"] == pytest.approx(1 / 3)


def test_maze_mse_counts_the_steps_a_short_plan_left_out():
    task = MazeTask(9)
    view = np.zeros((3, 3, 3), np.uint8)
    # A 1-action plan that predicts the current view perfectly: 63 of the 64 planned steps missing.
    one = Plan(np.zeros(1, np.int64), {"view": view[None]})
    out = task.episode_metrics(_trace([view], [(0, one)], [0.0], 8, exhausted=True, horizon=64))
    assert out["maze_mse"] == pytest.approx(63 / 64)
    # The same plan that reached the goal in its one step: only that step counts.
    done = task.episode_metrics(_trace([view], [(0, one)], [1.0], 0, horizon=64, terminated=True))
    assert done["maze_mse"] == 0.0
    # Predicting fewer views than it played: the unpredicted steps count as errors too.
    partial = Plan(np.zeros(4, np.int64), {"view": np.stack([view] * 4)})
    four = task.episode_metrics(_trace([view] * 4, [(0, partial)], [0.0] * 4, 3, exhausted=True, horizon=8))
    assert four["maze_mse"] == pytest.approx(4 / 8)


def test_failed_episode_scores_worst_values():
    assert MazeTask(15).failed_metrics() == {"distance": 30.0, "return": 0.0, "success": 0.0}
    assert SMNISTTask().failed_metrics() == {"mse": 4.0, "psnr": 0.0, "pair_accuracy": 0.0}


def test_task_lookup():
    assert task_for("MemoryMaze2D-15x15-v1").size == 15
    assert task_for("SMNIST-6.2k-v0").name == "smnist"
    assert task_for("BlindColorMatching-v0").primary == "success"
    with pytest.raises(InvalidEnvArgument, match="no task spec"):
        task_for("CartPole-v1")
    with pytest.raises(InvalidEnvArgument, match="not registered"):
        task_for("NoSuchEnv-v0")
