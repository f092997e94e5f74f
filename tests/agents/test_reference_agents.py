import gymnasium
import numpy as np
import pytest

from pomdp_plan_bench.agents import maze_map
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.experts.maze_bfs import shortest_path_actions
from pomdp_plan_bench.scoring.harness import ScoreConfig, score

MAZE = "MemoryMaze2D-9x9-v2"


@pytest.fixture(autouse=True)
def _no_cards(tmp_path, monkeypatch):
    monkeypatch.setenv("POMDP_BENCH_CARDS", str(tmp_path / "cards"))


def _score(env_id, agent, n, **kw):
    return score(ScoreConfig(env_id=env_id, agent=agent, episodes=n, **kw))


@pytest.mark.parametrize(
    "env_id, n", [(MAZE, 40), ("MemoryMaze2D-15x15-v1", 5), ("MemoryMaze2D-9x9-LongHorizon-v2", 5)]
)
@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_oracle_reaches_every_maze_goal(env_id, n):
    result = _score(env_id, "oracle", n)
    assert result.failed == 0
    assert result.metrics["return"].mean == 1.0
    assert result.metrics["distance"].mean == 0.0
    assert result.metrics["success"].mean == 1.0
    assert result.metrics["maze_mse"].mean == 0.0  # it predicts the views it will see exactly


def test_oracle_plan_is_a_shortest_path():
    from pomdp_plan_bench.agents.oracle import OracleAgent
    from pomdp_plan_bench.scoring.harness import make_task_spec, scoring_env_kwargs
    from pomdp_plan_bench.scoring.protocol import Privileged

    kwargs = scoring_env_kwargs(privileged=True)
    env = gymnasium.make(MAZE, **kwargs)
    agent = OracleAgent(make_task_spec(MAZE))
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        state = info["state"]
        plan = agent.plan_privileged(info["context"], obs, obs["goal"], Privileged(MAZE, kwargs, seed, state))
        best = shortest_path_actions(state["walls"], tuple(state["agent"]), tuple(state["goal"]))
        assert len(plan) == len(best)


def test_memoryless_far_below_context_oracle_on_the_maze():
    memoryless = _score(MAZE, "memoryless", 100)
    context = _score(MAZE, "context-oracle", 100)
    m, c = memoryless.metrics["return"], context.metrics["return"]
    assert c.mean - m.mean > 0.15
    assert c.mean - m.mean > 4 * np.hypot(c.stderr, m.stderr)
    assert context.metrics["distance"].mean < memoryless.metrics["distance"].mean - 2


def test_memoryless_far_below_context_oracle_on_smnist():
    memoryless = _score("SMNIST-v0", "memoryless", 4)
    context = _score("SMNIST-v0", "context-oracle", 4)
    assert context.metrics["mse"].mean < 1e-8 and context.metrics["pair_accuracy"].mean == 1.0
    assert memoryless.metrics["mse"].mean > 0.05 and memoryless.metrics["pair_accuracy"].mean == 0.0


def test_context_oracle_undoes_the_smnist_upscale():
    result = _score("SMNIST-3.5k-v0", "context-oracle", 2)
    assert result.metrics["mse"].mean < 1e-6 and result.metrics["pair_accuracy"].mean == 1.0


@pytest.mark.integration  # over a few seconds: out of the unit tier
@pytest.mark.parametrize("env_id", ["SMNIST-3.5k-Subset-v0", "SMNIST-6.2k-Subset-v0"])
def test_context_oracle_reads_the_pixel_subset(env_id):
    # The subset is rank-deficient (732 or 731 of 784), so the least-squares read is close, not exact.
    result = _score(env_id, "context-oracle", 3)
    assert result.failed == 0
    assert 1e-4 < result.metrics["mse"].mean < 0.03 and result.metrics["pair_accuracy"].mean == 1.0


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_context_oracle_follows_a_custom_subset():
    from pomdp_plan_bench.agents.context_oracle import SMNISTContextOracle
    from pomdp_plan_bench.scoring.harness import make_task_spec

    kwargs = {"split": "test", "mode": "plan", "subset_size": 1000, "subset_seed": 3}
    env = gymnasium.make("SMNIST-3.5k-Subset-v0", expose_state=True, **kwargs)
    spec = make_task_spec("SMNIST-3.5k-Subset-v0", kwargs)
    assert spec.env_kwargs["subset_seed"] == 3 and "split" not in spec.env_kwargs  # the task's, not the scoring's
    oracle = SMNISTContextOracle(spec)
    obs, info = env.reset(seed=1)
    plan = oracle.plan(info["context"], obs, None)
    error = np.mean((2 * plan.actions[:, 0] - info["state"]["target"]) ** 2)
    assert error < 0.02  # 1,000 of 1,764 pixels hold more of each digit than the registered 784
    _, other = gymnasium.make("SMNIST-3.5k-Subset-v0", split="test", mode="plan").reset(seed=1)
    with pytest.raises(AgentError, match="2000 in all"):  # a context of the registered subset's 784 pixels
        oracle.plan(other["context"], obs, None)


def test_maze_map_reconstruction_matches_the_true_map():
    env = gymnasium.make(MAZE, split="test", mode="plan", expose_state=True)
    found = 0
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        state, ctx = info["state"], info["context"]
        rmap = maze_map.reconstruct(ctx.observations["view"], ctx.actions, obs["view"])
        offset = state["agent"] - np.array(rmap.agent)  # relative -> absolute
        for (r, c), color in rmap.colors.items():
            assert tuple(state["colors"][r + offset[0], c + offset[1]]) == color
        goal = maze_map.find_goal(rmap, obs["goal"])
        true_goal = tuple(int(x) for x in state["goal"] - offset)
        if true_goal in rmap.colors:  # the context saw the goal cell: it must be recognised
            assert goal == true_goal
            found += 1
    assert found > 0


def test_random_agent_is_seeded_per_episode():
    a = _score(MAZE, "random", 6, seed=1)
    b = _score(MAZE, "random", 6, seed=1)
    assert [e.metrics for e in a.episodes] == [e.metrics for e in b.episodes]


def test_oracle_via_a_factory_string_gets_no_privileged_state():
    # The same factory named as module:factory is a user agent: no privileged channel, so it fails.
    result = _score(MAZE, "pomdp_plan_bench.agents.oracle:make", 2)
    assert result.failed == 2
    assert "privileged channel" in result.episodes[0].reason
    assert result.metrics["return"].mean == 0.0
