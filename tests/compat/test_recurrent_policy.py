"""The recurrent-policy adapter: the context goes through the memory first, then one action a step, closed loop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pomdp_plan_bench.agents.recurrent_policy import RecurrentPolicyAgent, SB3Policy
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.scoring.harness import ScoreConfig, score

HERE = Path(__file__).resolve().parent
MAZE = "MemoryMaze2D-9x9-v2"


class Recorder:
    """Answers action 7 and keeps every observation it was given in its state."""

    def act(self, observation, state):
        state = [] if state is None else state
        return 7, [*state, int(observation)]


def _context(values: list[int]) -> Context:
    return Context(observations=np.array(values), actions=np.zeros(len(values), dtype=np.int64))


def test_context_is_fed_once_then_one_action_per_plan() -> None:
    agent = RecurrentPolicyAgent(Recorder())
    plan = agent.plan(_context([10, 11, 12]), np.array(20), None)
    assert agent._state == [10, 11, 12, 20]
    assert plan.actions.tolist() == [7]
    # Closed loop: the harness appends the played step (observation 20) to the context.
    agent.plan(_context([10, 11, 12, 20]), np.array(21), None)
    assert agent._state == [10, 11, 12, 20, 21]
    agent.reset(1)
    agent.plan(_context([30]), np.array(31), None)
    assert agent._state == [30, 31]


def test_feed_context_false_starts_from_an_empty_memory() -> None:
    agent = RecurrentPolicyAgent(Recorder(), feed_context=False)
    agent.plan(_context([10, 11]), np.array(20), None)
    agent.plan(_context([10, 11, 20]), np.array(21), None)
    assert agent._state == [20, 21]


def test_preprocess_applies_to_context_and_live_observations() -> None:
    agent = RecurrentPolicyAgent(Recorder(), preprocess=lambda o: int(o) * 2)
    agent.plan(_context([1, 2]), np.array(3), None)
    assert agent._state == [2, 4, 6]


def test_harness_plays_a_declared_closed_loop_agent_without_a_flag(monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(HERE))
    result = score(ScoreConfig(env_id=MAZE, agent="compat_agents:floor_follower", episodes=3))
    assert result.replan_every == 1
    assert result.failed == 0
    # A one-action plan is not the whole episode: the policy walks until the goal, a wall or the horizon.
    assert max(r.steps for r in result.episodes) > 1


def test_a_given_replan_every_wins_over_the_declaration(monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(HERE))
    result = score(ScoreConfig(env_id=MAZE, agent="compat_agents:floor_follower", episodes=1, replan_every=3))
    assert result.replan_every == 3


def test_a_bad_declaration_is_an_agent_error(monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(HERE))
    with pytest.raises(AgentError, match="replan_every=0"):
        score(ScoreConfig(env_id=MAZE, agent="compat_agents:bad_declaration", episodes=1))


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_sb3_recurrent_ppo_is_scored_on_the_test_split(tmp_path: Path, monkeypatch) -> None:
    sb3_contrib = pytest.importorskip("sb3_contrib")
    import gymnasium as gym

    env = gym.make(MAZE, mode="explore", episode_length=64, obs_format="flat_float")
    model = sb3_contrib.RecurrentPPO(
        "MultiInputLstmPolicy",
        env,
        n_steps=64,
        batch_size=64,
        n_epochs=1,
        policy_kwargs={"lstm_hidden_size": 16},
        seed=0,
        device="cpu",
    )
    model.learn(64)
    model.save(tmp_path / "rppo.zip")
    monkeypatch.syspath_prepend(str(HERE))
    for agent in ("compat_agents:recurrent_ppo", "pomdp_plan_bench.agents.recurrent_policy:sb3_recurrent_ppo"):
        result = score(ScoreConfig(env_id=MAZE, agent=agent, checkpoint=str(tmp_path / "rppo.zip"), episodes=2))
        assert result.failed == 0 and result.replan_every == 1
        assert all(r.steps >= 1 for r in result.episodes)


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_sb3_factory_refuses_a_model_of_another_space(tmp_path: Path) -> None:
    sb3 = pytest.importorskip("stable_baselines3")
    import gymnasium as gym

    model = sb3.PPO(
        "MlpPolicy", gym.make("BlindColorMatching-v0", mode="explore"), n_steps=64, batch_size=64, device="cpu"
    )
    model.save(tmp_path / "bcm.zip")
    with pytest.raises(AgentError, match="scored with"):
        score(
            ScoreConfig(
                env_id=MAZE,
                agent="pomdp_plan_bench.agents.recurrent_policy:sb3_ppo",
                checkpoint=str(tmp_path / "bcm.zip"),
                episodes=1,
            )
        )


def test_sb3_factory_needs_a_checkpoint() -> None:
    with pytest.raises(AgentError, match="--checkpoint"):
        score(ScoreConfig(env_id=MAZE, agent="pomdp_plan_bench.agents.recurrent_policy:sb3_ppo", episodes=1))


def test_sb3_policy_keeps_the_lstm_state_between_steps() -> None:
    class Model:
        def __init__(self):
            self.starts = []

        def predict(self, observation, state, episode_start, deterministic):
            self.starts.append(bool(episode_start[0]))
            return np.int64(1), ("h", len(self.starts))

    model = Model()
    policy = SB3Policy(model)
    _, state = policy.act(np.zeros(2), None)
    _, state = policy.act(np.zeros(2), state)
    assert model.starts == [True, False] and state == ("h", 2)
