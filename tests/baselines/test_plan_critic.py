"""The learned chooser: a critic fitted on which samples reached the goal picks those, and a checkpoint carries it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from training_fixtures import minari_session_root, tiny_config, tiny_run  # noqa: F401

from pomdiffuser import plan_selection as sel
from pomdiffuser.agent import load, with_plan
from pomdiffuser.plan_critic import FEATURES, PlanCritic, fit_critic, plan_features
from pomdiffuser.selection_config import SelectionConfig
from pomdiffuser.training import train
from pomdp_plan_bench.errors import InvalidModelConfig, InvalidTrainConfig
from pomdp_plan_bench.scoring.harness import make_task_spec

MOVES = ((-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0))


def test_the_fitted_critic_picks_what_reached_the_goal():
    # 400 episodes of 8 samples; a sample reached the goal when it has few unverified steps, and
    # every other feature is noise
    rng = np.random.default_rng(0)
    e, n = 400, 8
    x = rng.uniform(0, 1, (e, n, len(FEATURES)))
    col = FEATURES.index("unverified")
    reached = x[:, :, col] < 0.15
    critic = fit_critic(x, reached)
    assert critic.weights[col] < 0 and abs(critic.weights[col]) == max(abs(w) for w in critic.weights)
    fresh = rng.uniform(0, 1, (200, n, len(FEATURES)))
    hit = fresh[:, :, col] < 0.15
    chosen = np.array([critic.choose(f) for f in fresh])
    picked = hit[np.arange(200), chosen]
    assert picked.sum() == hit.any(axis=1).sum()  # it finds the successful sample whenever there is one
    assert hit[:, 0].mean() < picked.mean()


def test_the_fit_refuses_data_that_cannot_teach_it():
    x = np.zeros((3, 4, len(FEATURES)))
    with pytest.raises(ValueError, match="no episode has both"):
        fit_critic(x, np.zeros((3, 4), bool))
    with pytest.raises(ValueError, match="features must be"):
        fit_critic(x[..., :2], np.zeros((3, 4), bool))


def test_features_describe_each_sample():
    # two samples walk right along a corridor the context saw and end on the seen goal; one invents a route up
    a, goal = np.full(2, 1.0), np.full(2, 9.0)
    seen = sel.seen_at(np.stack([a, a, goal]), np.array([[0, 1], [0, 2], [0, 3]]))
    right = np.stack([a * 0, a, a, goal])
    up = np.stack([a * 0, a * 5, a * 6, a * 7])
    actions = np.array([[3, 3, 3, 3], [3, 3, 3, 3], [0, 0, 0, 0]])
    positions = sel.plan_positions(actions, np.array(MOVES))
    checks = sel.check_plans(np.stack([right, right, up]), positions, seen, goal, np.array([0, 1]), 0.5)
    f = plan_features(checks, positions, actions)
    get = lambda name: f[:, FEATURES.index(name)]
    np.testing.assert_array_equal(get("reaches_goal"), [1, 1, 0])
    np.testing.assert_array_equal(get("goal_seen"), [1, 1, 0])
    np.testing.assert_allclose(get("steps_to_goal"), [3 / 4, 3 / 4, 1.0])
    np.testing.assert_allclose(get("confirmed"), [3 / 4, 3 / 4, 0.0])
    np.testing.assert_allclose(get("unverified"), [0.0, 0.0, 3 / 4])
    np.testing.assert_allclose(get("same_end"), [1.0, 1.0, 0.0])  # each agrees with the other goal-reaching one
    np.testing.assert_allclose(get("same_start"), [0.5, 0.5, 0.0])


def test_plan_settings_hold_a_critic_of_the_right_size():
    good = [0.0] * (len(FEATURES) + 1)
    assert SelectionConfig(samples=4, select="learned", odometry=MOVES, critic=good).critic == tuple(good)
    with pytest.raises(InvalidTrainConfig, match="critic"):
        SelectionConfig(samples=4, select="learned", odometry=MOVES)
    with pytest.raises(InvalidTrainConfig, match="critic"):
        SelectionConfig(samples=4, select="learned", odometry=MOVES, critic=good[:-1])
    with pytest.raises(InvalidTrainConfig, match="critic"):
        SelectionConfig(samples=4, select="learned", odometry=MOVES, critic=[float("nan")] * len(good))
    with pytest.raises(InvalidTrainConfig, match="no critic unless"):
        SelectionConfig(samples=4, select="consistent", odometry=MOVES, critic=good)
    with pytest.raises(InvalidTrainConfig, match="odometry"):
        SelectionConfig(samples=4, select="learned", critic=good)
    with pytest.raises(InvalidModelConfig, match="weights"):
        PlanCritic(weights=(1.0,))


def test_a_checkpoint_with_a_critic_plays_the_sample_the_critic_scores_highest(tmp_path, minari_session_root):
    checkpoint = train(tiny_config(tmp_path / "run", steps=3), tiny_run(tmp_path / "run"), progress=False).checkpoint
    weights = [0.0] * len(FEATURES)
    weights[FEATURES.index("unverified")] = -5.0
    weights[FEATURES.index("same_start")] = 1.0
    selection = {"samples": 6, "select": "learned", "odometry": MOVES, "critic": [0.0, *weights]}
    out = with_plan(checkpoint, tmp_path / "critic.pt", selection=selection)
    agent = load(make_task_spec("MemoryMaze2D-9x9-v2"), out, seed=0)
    assert agent.selection.select == "learned"
    env = gymnasium.make("MemoryMaze2D-9x9-v2", split="validation", mode="plan")
    obs, info = env.reset(seed=2)
    agent.reset(7)
    plan = agent.plan(info["context"], obs, obs["goal"])
    agent.reset(7)
    x = agent.inputs(info["context"], obs, obs["goal"])
    sampled = agent.sample_plans(x)
    features = agent.plan_features(x, sampled)
    best = int(np.argmax(features @ np.asarray(weights)))
    np.testing.assert_array_equal(plan.actions, sampled.actions.numpy()[best][: len(plan.actions)])
    env.close()


def test_the_critic_command_samples_the_maze_its_env_option_names(tmp_path, minari_session_root, monkeypatch, capsys):
    from pomdiffuser import fit_plan_critic

    checkpoint = train(tiny_config(tmp_path / "run", steps=3), tiny_run(tmp_path / "run"), progress=False).checkpoint
    # the training-map arrays come from the cache (a 3-step model reaches no goal to learn from);
    # the validation episodes are sampled and played for real
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1, (20, 4, len(FEATURES)))
    np.savez_compressed(
        tmp_path / "c-train.npz", features=x, reached=x[:, :, 0] < 0.5, picks=np.zeros(20, dtype=np.int64)
    )
    made: list[tuple[str, str]] = []
    real_make = gymnasium.make
    monkeypatch.setattr(
        gymnasium, "make", lambda env_id, **kw: made.append((env_id, kw.get("split"))) or real_make(env_id, **kw)
    )
    lh = "MemoryMaze2D-9x9-LongHorizon-v2"
    out = tmp_path / "critic.pt"
    argv = [str(checkpoint), "--env", lh, "--samples", "4", "--episodes", "2", "--cache", str(tmp_path / "c")]
    fit_plan_critic.main([*argv, "--write", str(out)])
    assert (lh, "validation") in made and {env_id for env_id, _ in made} == {lh}
    assert "validation maps, 2 episodes" in capsys.readouterr().out
    with np.load(tmp_path / "c-validation.npz") as f:
        assert f["features"].shape == (2, 4, len(FEATURES)) and f["reached"].shape == (2, 4)
    agent = load(make_task_spec(lh), out, seed=0)
    assert agent.selection.select == "learned" and agent.selection.samples == 4


@pytest.mark.parametrize("module", ["pomdiffuser.fit_plan_critic", "pomdiffuser.fit_plan_selection"])
def test_the_fitting_commands_name_a_bad_env_id_in_one_line(module):
    checkpoint = Path(__file__).resolve().parents[2] / "baselines/checkpoints/memorymaze2d-9x9-null-x0.pt"
    done = subprocess.run(
        [sys.executable, "-m", module, str(checkpoint), "--env", "NoSuchMaze-v0"], capture_output=True, text=True
    )
    assert done.returncode == 2
    assert done.stderr.startswith("error: env id 'NoSuchMaze-v0' is not registered") and "Traceback" not in done.stderr
