"""Score a closed-loop recurrent policy (an RL agent) on the plan-mode task.

`RecurrentPolicyAgent` turns anything with ``act(observation, state) -> (action, state)`` into a
scoring agent: before its first action it feeds the burn-in context through the policy's memory,
one observation at a time (the actions the policy answers are dropped: the expert acted then), and
from then on it returns one-action plans. It declares ``replan_every = 1``, so the harness plays it
closed loop without a ``--replan-every`` flag. `SB3Policy` wraps a Stable-Baselines3 model
(``RecurrentPPO`` or any other) and `CleanRLPolicy` a CleanRL-style LSTM module in that interface.
`sb3_recurrent_ppo` and `sb3_ppo` are ready factories for a saved SB3 model; ``--agent sb3:ALGO``
(`pomdp_plan_bench.agents.library_policies`) loads any algorithm's:

    pomdp-bench score MemoryMaze2D-9x9-v2 --checkpoint rppo.zip --agent sb3:RecurrentPPO
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any, Protocol, cast

import gymnasium as gym
import numpy as np

from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.envs.context_stream import observation_at
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.scoring.protocol import Plan, TaskSpec


class RecurrentPolicy(Protocol):
    """A closed-loop policy with memory; `state` is None at the start of an episode."""

    def act(self, observation: Any, state: Any) -> tuple[Any, Any]:
        """The action for `observation` and the memory after it."""


class RecurrentPolicyAgent:
    """An `Agent` that plays `policy` closed loop, its memory first fed the burn-in context.

    `preprocess` maps the env's observation to the one the policy was trained on (e.g.
    ``lambda o: format_observation(o, "flat_float")`` for a maze policy trained with that
    `obs_format`); it is applied to context and live observations alike. With
    ``feed_context=False`` the policy starts from an empty memory at the first plan observation.
    """

    replan_every = 1  # closed loop: the harness asks for one action at a time

    def __init__(
        self, policy: RecurrentPolicy, preprocess: Callable[[Any], Any] | None = None, feed_context: bool = True
    ) -> None:
        self.policy = policy
        self.preprocess = preprocess if preprocess is not None else (lambda observation: observation)
        self.feed_context = feed_context
        self.reset(0)

    def reset(self, seed: int) -> None:
        """Start an episode: empty memory, nothing of the context fed yet."""
        self._state: Any = None
        self._fed = 0  # context steps already through the policy's memory

    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        """One action: the context's new steps go through the memory, then the policy acts."""
        if not self.feed_context and self._fed == 0:
            self._fed = len(context)
        # Closed loop, the harness appends each played step to the context; the policy saw those already.
        for i in range(self._fed, len(context)):
            _, self._state = self.policy.act(self.preprocess(observation_at(context.observations, i)), self._state)
        action, self._state = self.policy.act(self.preprocess(observation), self._state)
        self._fed = len(context) + 1
        return Plan(actions=np.asarray(action)[None])


class SB3Policy:
    """A Stable-Baselines3 model as a `RecurrentPolicy` (`predict` with its LSTM state, if any)."""

    def __init__(self, model: Any, deterministic: bool = True) -> None:
        self.model = model
        self.deterministic = deterministic

    def act(self, observation: Any, state: Any) -> tuple[Any, Any]:
        """`model.predict` on one observation; `state` None marks the episode start."""
        start = np.array([state is None])
        # Writable copies: torch warns on (and cannot share) the read-only arrays the harness hands out.
        if isinstance(observation, dict):
            observation = {key: np.array(value) for key, value in observation.items()}
        else:
            observation = np.array(observation)
        action, state_out = self.model.predict(
            observation, state=state, episode_start=start, deterministic=self.deterministic
        )
        # A memoryless model returns no state; a marker keeps later steps from counting as starts.
        return action, (state_out if state_out is not None else ())


class CleanRLPolicy:
    """A CleanRL-style LSTM agent (``get_action_and_value(x, lstm_state, done)``) as a `RecurrentPolicy`.

    `initial_state` is the (h, c) pair for one env, e.g. two ``torch.zeros(num_layers, 1, hidden)``;
    `to_tensor` maps an observation to the (1, ...) float tensor the module takes.
    """

    def __init__(self, module: Any, initial_state: Any, to_tensor: Callable[[Any], Any]) -> None:
        self.module = module
        self.initial_state = initial_state
        self.to_tensor = to_tensor

    def act(self, observation: Any, state: Any) -> tuple[Any, Any]:
        """One `get_action_and_value` step, without gradients."""
        import torch

        start = state is None
        state = self.initial_state if start else state
        with torch.no_grad():
            done = torch.tensor([float(start)])
            action, *_, state = self.module.get_action_and_value(self.to_tensor(observation), state, done)
        return action[0].cpu().numpy(), state


def preprocess_for(space: gym.Space, task: TaskSpec) -> Callable[[Any], Any] | None:
    """The map from the scored env's observations to a policy's `space`: None where they agree; the
    flat layout (`pomdp_plan_bench.flat_layout`: sorted keys, [0, 1] if the Box's bounds are) for a
    flat Box of the scored env's size; the maze `obs_format` whose space is `space`; else AgentError."""
    from pomdp_plan_bench.envs.maze.env import OBS_FORMATS, format_observation, observation_space
    from pomdp_plan_bench.flat_layout import flat_size, flat_vector

    if space == task.observation_space:
        return None
    scored = task.observation_space
    if isinstance(space, gym.spaces.Box) and space.shape == (flat_size(scored),):  # a flattened-env policy
        layout = "flat_float" if np.all(space.high <= 1.0) else "flat"
        return partial(flat_vector, space=scored, layout=layout)
    if isinstance(scored, gym.spaces.Dict) and "view" in scored.spaces:
        view_size = cast("tuple[int, ...]", scored["view"].shape)[0]
        if scored == observation_space(view_size, "image"):
            for obs_format in OBS_FORMATS:
                if space == observation_space(view_size, obs_format):
                    return partial(format_observation, obs_format=obs_format)
    raise AgentError(
        f"the policy takes observations in {space}, but {task.env_id} is scored with {scored}; "
        "train on the registered env (a maze may use any obs_format), or wrap the policy in "
        "RecurrentPolicyAgent with a preprocess function."
    )


def _sb3_agent(algorithm: str, task: TaskSpec, checkpoint: Path | None) -> RecurrentPolicyAgent:
    if checkpoint is None:
        raise AgentError(f"agent sb3_{algorithm.lower()} needs --checkpoint MODEL.zip (a model saved with model.save).")
    try:
        if algorithm == "RecurrentPPO":
            from sb3_contrib import RecurrentPPO as algo
        else:
            from stable_baselines3 import PPO as algo
    except ImportError as e:
        raise AgentError(
            f'agent sb3_{algorithm.lower()} needs Stable-Baselines3 ({e}); install it with pip install -e ".[sb3]".'
        ) from e
    model = algo.load(checkpoint, device="cpu")
    return RecurrentPolicyAgent(SB3Policy(model), preprocess=preprocess_for(model.observation_space, task))


def sb3_recurrent_ppo(task: TaskSpec, checkpoint: Path | None, seed: int) -> RecurrentPolicyAgent:
    """Factory: a saved sb3-contrib `RecurrentPPO` model (`--checkpoint model.zip`), closed loop."""
    return _sb3_agent("RecurrentPPO", task, checkpoint)


def sb3_ppo(task: TaskSpec, checkpoint: Path | None, seed: int) -> RecurrentPolicyAgent:
    """Factory: a saved Stable-Baselines3 `PPO` model (`--checkpoint model.zip`), closed loop."""
    return _sb3_agent("PPO", task, checkpoint)
