"""`--agent sb3:ALGO`, `--agent torchscript` and `--agent d3rlpy`: other libraries' saved policies, scored as saved.

Each is trained (a few steps) and saved with the real library, then scored closed loop through the
harness on the test split. The d3rlpy test is slow and needs d3rlpy: importable here, or a Python
with it named by $POMDP_BENCH_D3RLPY_PYTHON (d3rlpy pins another Gymnasium, so it lives in its own
venv: ``python -m venv /tmp/d3 && /tmp/d3/bin/pip install torch==2.13.0 d3rlpy``).
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import pomdp_plan_bench.data as D
from pomdp_plan_bench.data.offline import offline_arrays
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.scoring.harness import ScoreConfig, make_task_spec, score
from pomdp_plan_bench.scoring.loading import load_agent, resolve_agent

ENV_ID = "MemoryMaze2D-9x9-v2"  # the maze id the policies are trained and scored on
ROOT = Path(__file__).resolve().parents[2]
torch = pytest.importorskip("torch")


def _score(agent: str, checkpoint: Path, episodes: int = 2):
    result = score(ScoreConfig(env_id=ENV_ID, agent=agent, checkpoint=str(checkpoint), episodes=episodes))
    assert result.failed == 0, [e.reason for e in result.episodes]
    assert result.replan_every == 1  # closed loop, declared by the adapter
    return result


def _mlp(inputs: int, outputs: int):
    torch.manual_seed(0)
    return torch.nn.Sequential(torch.nn.Linear(inputs, 16), torch.nn.ReLU(), torch.nn.Linear(16, outputs))


@pytest.fixture
def sb3_ppo(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    env = gym.make(ENV_ID, mode="explore", episode_length=64, obs_format="flat_float")
    model = sb3.PPO("MultiInputPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    path = tmp_path / "ppo.zip"
    model.learn(64).save(path)
    return path


def test_a_saved_sb3_model_scores_as_sb3_algo(sb3_ppo):
    assert resolve_agent("sb3:PPO") == ("pomdp_plan_bench.agents.library_policies:sb3_PPO", False)
    _score("sb3:PPO", sb3_ppo)


def test_an_sb3_model_on_a_flattened_env_gets_the_flat_layout(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    env = gym.wrappers.FlattenObservation(gym.make(ENV_ID, mode="explore", episode_length=64, obs_format="flat_float"))
    assert env.observation_space.shape == (54,)
    path = tmp_path / "flat.zip"
    sb3.PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu").learn(64).save(path)
    _score("sb3:PPO", path, episodes=1)


def test_a_torchscript_policy_scores_and_answers_the_layouts_vector(tmp_path):
    path = tmp_path / "policy.pt"
    torch.jit.save(torch.jit.script(_mlp(54, 4)), str(path))  # (1, 54) -> (1, 4) action scores
    _score("torchscript", path)
    task = make_task_spec(ENV_ID)
    agent = load_agent("torchscript", task, path, 0).agent
    obs, info = gym.make(ENV_ID, split="test").reset(seed=0)
    plan = agent.plan(info["context"], obs, obs["goal"])
    goal_first = np.concatenate([obs["goal"].ravel(), obs["view"].ravel()]).astype(np.float32) / 255
    expected = _mlp(54, 4)(torch.as_tensor(goal_first)[None]).argmax().item()
    assert plan.actions.tolist() == [expected]  # sorted keys (goal, view), scaled to [0, 1]


def test_a_policy_of_the_wrong_input_size_is_refused_before_any_episode(tmp_path):
    path = tmp_path / "small.pt"
    torch.jit.save(torch.jit.script(_mlp(27, 4)), str(path))
    with pytest.raises(
        AgentError, match=r"does not take \(1, 54\) float32 batches in layout 'flat_float' \(keys goal, view"
    ):
        load_agent("torchscript", make_task_spec(ENV_ID), path, 0)


def test_a_file_of_the_other_kind_is_named(tmp_path, sb3_ppo):
    script = tmp_path / "policy.pt"
    torch.jit.save(torch.jit.script(_mlp(54, 4)), str(script))
    with pytest.raises(AgentError, match="TorchScript file: use --agent torchscript"):
        load_agent("sb3:PPO", make_task_spec(ENV_ID), script, 0)
    with pytest.raises(AgentError, match="is an SB3 model; use --agent sb3:ALGO"):
        load_agent("d3rlpy", make_task_spec(ENV_ID), sb3_ppo, 0)
    with pytest.raises(AgentError, match="needs a flat layout"):
        resolve_agent("torchscript:image")
    with pytest.raises(AgentError, match="needs the algorithm class"):
        resolve_agent("sb3")


TRAIN_D3RLPY = textwrap.dedent(
    """
    import sys

    import d3rlpy
    import numpy as np

    data = np.load(sys.argv[1])
    dataset = d3rlpy.dataset.MDPDataset(
        data["observations"], data["actions"], data["rewards"], data["terminals"], data["timeouts"],
        action_space=d3rlpy.constants.ActionSpace.DISCRETE, action_size=4,
    )
    bc = d3rlpy.algos.DiscreteBCConfig(batch_size=32).create(device="cpu:0")
    bc.fit(dataset, n_steps=20, n_steps_per_epoch=20, show_progress=False, save_interval=10**9)
    bc.save_policy(sys.argv[2])
    """
)


def _d3rlpy_python() -> str | None:
    if importlib.util.find_spec("d3rlpy") is not None:
        import sys

        return sys.executable
    return os.environ.get("POMDP_BENCH_D3RLPY_PYTHON")


@pytest.mark.slow
@pytest.mark.skipif(
    _d3rlpy_python() is None,
    reason="d3rlpy is not importable; it pins gymnasium 1.0, so give it its own venv (python -m venv /tmp/d3 && "
    "/tmp/d3/bin/pip install torch==2.13.0 d3rlpy) and set POMDP_BENCH_D3RLPY_PYTHON=/tmp/d3/bin/python",
)
def test_a_d3rlpy_policy_trained_on_offline_arrays_scores_as_saved(tmp_path, monkeypatch):
    card = (ROOT / "datasets" / "memorymaze2d-9x9-mini.toml").read_text().split("[canonical]")[0]
    card = card.replace("num_episodes = 64", "num_episodes = 2").replace("episode_length = 1000", "episode_length = 64")
    (tmp_path / "cards").mkdir()
    (tmp_path / "cards" / "maze-d3.toml").write_text(
        card.replace("expert-mini-v2", "expert-d3-v2").replace("shard_size = 16", "shard_size = 2")
    )
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    monkeypatch.setenv("POMDP_BENCH_CARDS", str(tmp_path / "cards"))
    D.collect(D.find_card("maze-d3"), progress=False)
    arrays = offline_arrays(D.load("maze-d3"))
    np.savez(tmp_path / "arrays.npz", **arrays.as_dict())
    (tmp_path / "train.py").write_text(TRAIN_D3RLPY)
    policy = tmp_path / "policy.pt"
    subprocess.run(
        [_d3rlpy_python(), str(tmp_path / "train.py"), str(tmp_path / "arrays.npz"), str(policy)],
        check=True,
        cwd=tmp_path,
        timeout=600,
        env={**os.environ, "PYTHONPATH": ""},  # d3rlpy's own venv: none of this suite on its path
    )
    monkeypatch.delenv("POMDP_BENCH_CARDS")
    _score("d3rlpy", policy)
