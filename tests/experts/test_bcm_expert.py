"""BcmExpert: solves the configurations within the episode limit, explores only what it must."""

import numpy as np
import pytest

from pomdp_plan_bench.envs.bcm.configurations import (
    consistent_indices,
    determined_moves,
    enumerate_configurations,
    split_indices,
)
from pomdp_plan_bench.envs.bcm.env import BlindColorMatchingEnv
from pomdp_plan_bench.experts.base import make_expert
from pomdp_plan_bench.experts.bcm_expert import BcmExpert


def _solve(env: BlindColorMatchingEnv, seed: int, check_spaces: bool = False) -> tuple[BcmExpert, int, bool, dict]:
    obs, info = env.reset(seed=seed)
    expert = make_expert(env)
    expert.reset(env, seed=seed)
    for t in range(env.max_episode_steps):  # noqa: B007 (t is the episode's length after the loop)
        action = expert.act(obs, info)
        obs, reward, terminated, truncated, info = env.step(action)
        if check_spaces:
            assert env.action_space.contains(action) and env.observation_space.contains(obs)
        if terminated or truncated:
            break
    return expert, t + 1, terminated and reward == 1.0, info


def _check_exploration(expert: BcmExpert, config_index: int) -> None:
    config = enumerate_configurations()[config_index]
    assert len(set(expert.visited)) == len(expert.visited) < 6
    facts = {s: config.contents[s] for s in expert.visited}
    assert determined_moves(consistent_indices(facts)) == config.moves == expert.moves
    # it stopped as soon as it could: one spot fewer would not have settled the moves
    fewer = {s: config.contents[s] for s in expert.visited[:-1]}
    assert determined_moves(consistent_indices(fewer)) is None


def test_make_expert_finds_the_bcm_expert():
    env = BlindColorMatchingEnv(mode="explore")
    env.reset(seed=0)
    assert isinstance(make_expert(env), BcmExpert)
    env.close()


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_expert_solves_a_seeded_sample_and_explores_only_what_it_must():
    env = BlindColorMatchingEnv(mode="explore", split="test", expose_state=True)
    for seed in (0, 17, 29):
        expert, steps, solved, info = _solve(env, seed, check_spaces=True)
        assert solved and info["placed"] == 3 and steps < 3000, (seed, steps)
        _check_exploration(expert, split_indices("test")[seed])
    env.close()


def test_exploration_order_depends_on_the_expert_seed():
    env = BlindColorMatchingEnv(mode="explore", split="all")
    env.reset(seed=40)
    orders = set()
    for expert_seed in range(6):
        env.reset(seed=40)
        expert = BcmExpert()
        expert.reset(env, seed=expert_seed)
        obs = env.blind_observation()
        for _ in range(400):  # the first spots are sensed well within 400 steps
            obs, *_ = env.step(expert.act(obs, {}))
        orders.add(tuple(expert.visited))
    assert len(orders) > 1
    env.close()


@pytest.mark.slow
def test_expert_solves_every_one_of_the_192_configurations():
    env = BlindColorMatchingEnv(mode="explore", split="all")
    lengths = []
    for seed in range(192):
        expert, steps, solved, info = _solve(env, seed)
        assert solved, (seed, steps, info["placed"])
        _check_exploration(expert, seed)
        lengths.append(steps)
    assert max(lengths) < 3000
    print(f"expert: 192/192 solved, steps mean {np.mean(lengths):.0f}, min {min(lengths)}, max {max(lengths)}")
    env.close()
