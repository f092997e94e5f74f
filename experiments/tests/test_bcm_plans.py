"""The BCM plan figure (experiments/bcm_plans.py): the three trajectories it draws are the ones it names."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from bcm_plans import figure, runs_of

from pomdp_plan_bench.scoring.protocol import Plan


class ExpertReplay:
    """Plans the expert's own remaining actions, imagining the joints stay where they are."""

    def __init__(self, env: gym.Env) -> None:
        self.env = env

    def reset(self, seed: int) -> None:
        pass

    def plan(self, context, observation, goal) -> Plan:
        actions = self.env.unwrapped.expert_actions()[len(context.actions) :]
        return Plan(actions=actions, observations=np.repeat(observation[None], len(actions), axis=0))


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_expert_plan_executes_as_the_expert_and_the_figure_is_written(tmp_path):
    env = gym.make("pomdp_plan_bench:BlindColorMatching-v0", split="test")
    runs = runs_of(env, ExpertReplay(env), seed=0)
    assert runs.expert_placed == runs.executed_placed == 3  # the expert's plan places the last cube
    np.testing.assert_array_equal(runs.executed, runs.expert)  # the same actions from the same state
    assert runs.planned.shape == (len(runs.executed) - 1, 7)  # one imagined step per action
    figure([(0, runs)], "expert replay", tmp_path / "plans.png")
    assert (tmp_path / "plans.png").stat().st_size > 10_000
