import gymnasium
import numpy as np
import pytest

from pomdp_plan_bench.agents import REFERENCE_AGENTS
from pomdp_plan_bench.agents.bcm_context_oracle import BCMContextOracle, reconstruct
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.envs.bcm.configurations import enumerate_configurations
from pomdp_plan_bench.envs.bcm.kinematics import JOINT_LIMITS, SPOT_XY
from pomdp_plan_bench.scoring.harness import ScoreConfig, make_task_spec, score

BCM = "BlindColorMatching-v0"
MDP = "BlindColorMatching-MDP-v0"


@pytest.fixture(autouse=True)
def _no_cards(tmp_path, monkeypatch):
    monkeypatch.setenv("POMDP_BENCH_CARDS", str(tmp_path / "cards"))


@pytest.fixture(scope="module")
def episode():
    """Test episode 1 in plan mode (with its hidden state) and the same layout at its start."""
    env = gymnasium.make(BCM, split="test", mode="plan", expose_state=True)
    obs, info = env.reset(seed=1)
    start = gymnasium.make(BCM, split="test", mode="explore", expose_state=True)
    _, start_info = start.reset(seed=1)
    yield obs, info, start_info["state"]
    env.close()
    start.close()


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_scored_through_the_harness_it_beats_memoryless_and_never_sees_the_env(monkeypatch):
    assert REFERENCE_AGENTS["context-oracle"].privileged is False
    assert not hasattr(BCMContextOracle, "plan_privileged")
    calls = []
    real_plan = BCMContextOracle.plan

    def spy(self, context, observation, goal):
        calls.append(
            (
                type(context),
                observation,
                goal,
                context.observations.flags.writeable,
                [type(v) for v in vars(self).values()],
            )
        )
        return real_plan(self, context, observation, goal)

    monkeypatch.setattr(BCMContextOracle, "plan", spy)
    # In this process (isolate=False), so the spy sees the calls; `score` gives the agent the same copies
    # through its own process by default.
    context = score(ScoreConfig(env_id=BCM, agent="context-oracle", episodes=3, isolate=False))
    memoryless = score(ScoreConfig(env_id=BCM, agent="memoryless", episodes=3))
    assert context.failed == 0 and len(calls) == 3
    for ctx_type, observation, goal, writeable, attribute_types in calls:
        assert ctx_type is Context and goal is None and not writeable
        assert isinstance(observation, np.ndarray) and observation.shape == (22,) and not observation.flags.writeable
        assert not any(issubclass(t, gymnasium.Env) for t in attribute_types)
    ours = [e.metrics["placed"] for e in context.episodes]
    theirs = [e.metrics["placed"] for e in memoryless.episodes]
    assert all(a >= b for a, b in zip(ours, theirs))
    assert context.metrics["success"].mean >= 2 / 3
    assert context.metrics["placed"].mean > memoryless.metrics["placed"].mean


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_mdp_variant_solves_an_episode():
    result = score(ScoreConfig(env_id=MDP, agent="context-oracle", episodes=1))
    assert result.failed == 0 and result.metrics["success"].mean == 1.0


def test_reconstruction_matches_the_hidden_state(episode):
    obs, info, start_state = episode
    knowledge = reconstruct(info["context"].observations, obs)
    truth = enumerate_configurations()[int(info["state"]["configuration"])]
    assert int(info["state"]["configuration"]) in knowledge.candidates
    assert knowledge.moves == truth.moves
    for spot, content in knowledge.facts.items():
        assert truth.contents[spot] == content
    assert set(knowledge.cube_xy) <= set(truth.cube_spots)
    for i, spot in enumerate(truth.cube_spots):
        if spot in knowledge.cube_xy:  # where the cube first rested = where the layout put it
            assert np.allclose(knowledge.cube_xy[spot], start_state["cube_pos"][i, :2], atol=1e-3)
    assert knowledge.holding == (info["state"]["held"] >= 0)
    np.testing.assert_array_equal(knowledge.q, obs[:7].astype(np.float64))


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_rebuilt_plan_tracks_the_episode_and_is_deterministic(episode):
    obs, info, _ = episode
    agent = BCMContextOracle(make_task_spec(BCM))
    agent.reset(7)
    first = agent.plan(info["context"], obs, None)
    assert agent.last_rebuilt and agent.last_divergence < 1e-2
    agent.reset(7)
    second = agent.plan(info["context"], obs, None)
    np.testing.assert_array_equal(first.actions, second.actions)
    assert first.actions.shape == (192, 8) and first.actions.dtype == np.float32
    # The plan differs from holding still: the last cube still has to be placed.
    assert np.ptp(first.actions[:, :7], axis=0).max() > 0.1


def test_a_context_the_expert_did_not_make_falls_back_to_holding(episode):
    obs, info, _ = episode
    actions = np.array(info["context"].actions)
    actions[5, 0] = np.float32(actions[5, 0] + 0.01)  # no draw of the expert makes this action
    agent = BCMContextOracle(make_task_spec(BCM))
    plan = agent.plan(Context(info["context"].observations, actions), obs, None)
    assert not agent.last_rebuilt
    np.testing.assert_allclose(plan.actions[:, :7], np.repeat(obs[None, :7] / JOINT_LIMITS, 192, axis=0), rtol=1e-6)
    assert np.all(plan.actions[:, 7] == (1.0 if obs[7] > 0.5 else -1.0))


def test_cubes_never_sensed_stand_at_their_nominal_spot():
    knowledge = reconstruct(np.zeros((4, 22), dtype=np.float32), np.zeros(22, dtype=np.float32))
    assert knowledge.facts == {} and len(knowledge.candidates) == 192 and knowledge.moves is None
    config = enumerate_configurations()[0]
    layout = knowledge.layout(config)
    np.testing.assert_array_equal(layout.cube_xy, SPOT_XY[list(config.cube_spots)])
    np.testing.assert_array_equal(layout.cube_yaw, np.zeros(3))
