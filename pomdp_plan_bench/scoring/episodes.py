"""Playing one scored episode: the env in this process, the agent behind a :class:`Planner`.

Open loop (the paper's protocol, the default): one plan per episode, executed action by action
until the env ends the episode or the plan runs out; a plan shorter than the env's horizon ends the
episode when it runs out ("plan exhausted": the task scores it as if truncated there). With
``replan_every=k`` (closed loop, an extension): the first k actions of each plan are played, then
the agent plans again with the steps played so far appended to the context.
"""

from __future__ import annotations

import time
from typing import Any, Protocol, cast

import gymnasium
import numpy as np

from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.errors import AgentError, InvalidAction
from pomdp_plan_bench.scoring.agent_process import AgentClient, AgentFailure, Limits
from pomdp_plan_bench.scoring.loading import LoadedAgent
from pomdp_plan_bench.scoring.protocol import Plan, Privileged, PrivilegedAgent, TaskSpec, readonly_copy, validate_plan
from pomdp_plan_bench.scoring.results import EpisodeRecord
from pomdp_plan_bench.scoring.tasks import EpisodeTrace, Task


class Planner(Protocol):
    """The harness's view of an agent: reset per episode, plan on demand; failures raise AgentFailure."""

    name: str
    privileged: bool

    def begin(self, seed: int, deadline: float) -> None:
        """Get ready for an episode (start the agent if needed) and pass it its per-episode seed."""

    def plan(
        self, context: Context, observation: Any, goal: Any, privileged: Privileged | None, deadline: float
    ) -> Plan:
        """One unvalidated plan."""

    def close(self) -> None:
        """Release the agent."""


class InProcessPlanner:
    """A trusted agent run in the harness's process (the privileged oracle, diagnostics)."""

    def __init__(self, loaded: LoadedAgent) -> None:
        self.loaded, self.name, self.privileged = loaded, loaded.name, loaded.privileged

    def begin(self, seed: int, deadline: float) -> None:
        reset = getattr(self.loaded.agent, "reset", None)
        if callable(reset):
            try:
                reset(seed)
            except Exception as e:
                raise AgentFailure(f"agent {self.name!r}: reset(seed) raised {type(e).__name__}: {e}", False) from e

    def plan(
        self, context: Context, observation: Any, goal: Any, privileged: Privileged | None, deadline: float
    ) -> Plan:
        try:
            if privileged is not None:
                return cast(PrivilegedAgent, self.loaded.agent).plan_privileged(context, observation, goal, privileged)
            return self.loaded.agent.plan(context, observation, goal)
        except Exception as e:  # whatever the agent's own code raises
            raise AgentFailure(f"agent {self.name!r} raised {type(e).__name__}: {e}", False) from e

    def close(self) -> None:
        pass


class ProcessPlanner:
    """An agent in its own process, restarted for the next episode after it died or was killed."""

    privileged = False

    def __init__(self, client: AgentClient) -> None:
        self.client, self.name = client, client.agent

    def begin(self, seed: int, deadline: float) -> None:
        if not self.client.alive:
            self.client.start()
        self.client.reset(seed, deadline)

    def plan(
        self, context: Context, observation: Any, goal: Any, privileged: Privileged | None, deadline: float
    ) -> Plan:
        return self.client.plan(context, observation, goal, deadline)

    def close(self) -> None:
        self.client.close()


def episode_agent_seed(seed: int, env_seed: int) -> int:
    """The seed an agent's `reset` gets for an episode: independent of worker assignment."""
    return int(np.random.SeedSequence([seed, env_seed]).generate_state(1)[0])


def _stack_history(context: Context, observations: list, actions: list) -> Context:
    """The context extended with the steps played so far (closed loop)."""
    if not actions:
        return context
    acts = np.concatenate([np.asarray(context.actions), np.asarray(actions, dtype=np.asarray(context.actions).dtype)])
    obs: Any
    if isinstance(context.observations, dict):
        obs = {
            k: np.concatenate([np.asarray(v), np.stack([o[k] for o in observations])])
            for k, v in context.observations.items()
        }
    else:
        obs = np.concatenate([np.asarray(context.observations), np.stack(observations)])
    return Context(observations=obs, actions=acts)


def _copy_obs(obs: Any) -> Any:
    if isinstance(obs, dict):
        return {k: np.array(v, copy=True) for k, v in obs.items()}
    return np.array(obs, copy=True)


def _env_action(action: np.ndarray, space: gymnasium.Space) -> Any:
    if isinstance(space, gymnasium.spaces.Discrete):
        return np.int64(action)
    return np.asarray(action, dtype=space.dtype)


def run_episode(
    env: gymnasium.Env,
    planner: Planner | LoadedAgent,
    spec: TaskSpec,
    task: Task,
    index: int,
    env_seed: int,
    run_seed: int,
    replan_every: int | None,
    env_kwargs: dict,
    limits: Limits | None = None,
    record_seed: int | None = None,
) -> EpisodeRecord:
    """Play one episode. A failure of the agent (it raised, hung, died, planned badly, or sent an
    action the env refused) is recorded as a failed episode; an error of the env itself propagates.
    `record_seed` is the seed written in the record (a secret run hides the real one)."""
    if isinstance(planner, LoadedAgent):
        planner = InProcessPlanner(planner)
    limits = limits or Limits()
    shown_seed = env_seed if record_seed is None else record_seed
    obs, info = env.reset(seed=env_seed)
    info = dict(info)
    context = info.pop("context")
    state = info.pop("state", None)
    trace = EpisodeTrace(
        env_id=spec.env_id,
        env_kwargs=env_kwargs,
        seed=env_seed,
        observations=[],
        actions=[],
        rewards=[],
        reset_info=info,
        final_info=info,
        final_observation=obs,
        horizon=spec.horizon,
    )
    deadline = time.monotonic() + (limits.episode_s if limits.episode_s is not None else 1e9)
    try:
        planner.begin(episode_agent_seed(run_seed, env_seed), deadline)
        done = False
        while not done:
            ctx = readonly_copy(_stack_history(context, trace.observations, trace.actions))
            privileged = None
            if planner.privileged:
                privileged = Privileged(
                    env_id=spec.env_id,
                    env_kwargs=dict(env_kwargs),
                    seed=env_seed,
                    state=readonly_copy(state) if state is not None else {},
                )
            goal = obs["goal"] if spec.has_goal else None
            raw = planner.plan(ctx, readonly_copy(obs), readonly_copy(goal), privileged, deadline)
            try:
                plan = validate_plan(raw, spec, planner.name)
            except AgentError as e:
                raise AgentFailure(str(e), False) from e
            trace.plans.append((len(trace.actions), plan))
            n = len(plan) if replan_every is None else min(replan_every, len(plan))
            for k in range(n):
                action = plan.actions[k]
                trace.observations.append(_copy_obs(obs))  # an env may reuse its buffers
                trace.actions.append(action)
                try:
                    obs, reward, terminated, truncated, step_info = env.step(_env_action(action, spec.action_space))
                except InvalidAction as e:
                    raise AgentFailure(
                        f"agent {planner.name!r}: plan action {k} was refused by the env: {e}", False
                    ) from e
                trace.rewards.append(float(reward))
                trace.final_info, trace.final_observation = step_info, obs
                if terminated or truncated:
                    trace.terminated, trace.truncated, done = bool(terminated), bool(truncated), True
                    break
            if not done and (replan_every is None or n < replan_every):
                trace.plan_exhausted, done = True, True
                if task.full_plan:
                    raise AgentFailure(
                        f"agent {planner.name!r} on {spec.env_id}: the plan ended after {len(trace.actions)} "
                        f"of {spec.horizon} steps; this task scores only complete plans of {spec.horizon} actions.",
                        False,
                    )
    except AgentFailure as fault:
        return EpisodeRecord(
            index=index,
            seed=shown_seed,
            status="failed",
            metrics=task.failed_metrics(),
            steps=len(trace.actions),
            reason=fault.reason,
        )
    return EpisodeRecord(
        index=index, seed=shown_seed, status="ok", metrics=task.episode_metrics(trace), steps=len(trace.actions)
    )
