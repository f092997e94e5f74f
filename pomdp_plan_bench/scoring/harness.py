"""The scoring harness: play test episodes with an agent and summarize its metrics.

Episode i is the env made with ``split="test", mode="plan"`` and reset with ``seed=i`` (for the
mazes, test map i). Before each episode the agent's optional ``reset(seed)`` gets a seed derived
from (run seed, episode seed), so a run's numbers do not depend on how episodes are spread over
worker processes. The agent sees read-only copies of the context, observation and goal; nothing
else of the env.

Open loop (the paper's protocol, the default): one plan per episode, executed action by action
until the env ends the episode or the plan runs out; a plan shorter than the env's horizon ends the
episode when it runs out ("plan exhausted": the task scores it as if truncated there). With
``replan_every=k`` (closed loop, an extension): the first k actions of each plan are played, then
the agent plans again with the steps played so far appended to the context.
"""
from __future__ import annotations

import dataclasses
import multiprocessing
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

import pomdp_plan_bench
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.errors import AgentError, InvalidAction, InvalidEnvArgument
from pomdp_plan_bench.scoring.loading import LoadedAgent, file_sha256, load_agent
from pomdp_plan_bench.scoring.protocol import Plan, Privileged, TaskSpec, readonly_copy
from pomdp_plan_bench.scoring.results import EpisodeRecord, MetricSummary, ScoreResult
from pomdp_plan_bench.scoring.splits import SCORE_SPLIT, check_dataset_version, check_test_split_unused
from pomdp_plan_bench.scoring.tasks import (
    EpisodeTrace,
    TaskProtocol,
    resolve_spec,
    task_for,
)

_HORIZON_ATTRS = ("plan_horizon", "horizon", "plan_length")


@dataclass(frozen=True)
class ScoreConfig:
    """Everything that defines a scoring run (its JSON records all of it)."""

    env_id: str
    agent: str
    checkpoint: str | None = None
    episodes: int = 100
    seed: int = 0
    workers: int = 1
    replan_every: int | None = None
    dataset_id: str | None = None
    cards_dir: str | None = None  # folder of dataset cards for the split check (default: datasets/)
    label: str | None = None  # leaderboard name, e.g. "SSM-POMDiffuser" (two checkpoints of one agent string differ)


def scoring_env_kwargs(privileged: bool) -> dict:
    """The kwargs of the env episodes are scored on; hidden state only for a privileged agent."""
    kwargs: dict[str, Any] = {"split": SCORE_SPLIT, "mode": "plan"}
    if privileged:
        kwargs["expose_state"] = True
    return kwargs


def make_task_spec(env_id: str) -> TaskSpec:
    """Describe the task to an agent factory (spaces, horizon), closing the env used to read them."""
    spec = resolve_spec(env_id)
    env = gymnasium.make(spec.id, **scoring_env_kwargs(False))
    try:
        # The suite's envs name their plan budget differently (SMNIST plan_length, the maze params.horizon).
        holders = [env.unwrapped, getattr(env.unwrapped, "params", None)]
        horizon = next((int(getattr(h, a)) for h in holders for a in _HORIZON_ATTRS
                        if getattr(h, a, None) is not None), spec.max_episode_steps)
        if horizon is None:
            raise InvalidEnvArgument(f"{env_id}: the env declares no plan horizon (an attribute {' / '.join(_HORIZON_ATTRS)}).")
        obs_space = env.observation_space
        has_goal = isinstance(obs_space, gymnasium.spaces.Dict) and "goal" in obs_space.spaces
        return TaskSpec(env_id=spec.id, env_spec=spec, observation_space=obs_space,
                        action_space=env.action_space, horizon=int(horizon), has_goal=has_goal)
    finally:
        env.close()


def episode_agent_seed(seed: int, env_seed: int) -> int:
    """The seed an agent's `reset` gets for an episode: independent of worker assignment."""
    return int(np.random.SeedSequence([seed, env_seed]).generate_state(1)[0])


def validate_plan(plan: Any, task: TaskSpec, agent: str) -> Plan:
    """Return `plan` if it is a well-formed Plan for `task`; else raise AgentError saying what is wrong."""
    where = f"agent {agent!r} on {task.env_id}"
    if not isinstance(plan, Plan):
        raise AgentError(f"{where}: plan() returned a {type(plan).__name__}, expected a pomdp_plan_bench.scoring.Plan.")
    actions = np.asarray(plan.actions)
    space = task.action_space
    want_shape = tuple(space.shape or ())
    if actions.ndim != 1 + len(want_shape) or tuple(actions.shape[1:]) != want_shape or len(actions) == 0:
        raise AgentError(f"{where}: plan actions have shape {actions.shape}, expected (H, {', '.join(map(str, want_shape))}) "
                         f"with H >= 1 (H = {task.horizon} for the full horizon).".replace("(H, )", "(H,)"))
    if isinstance(space, gymnasium.spaces.Discrete):
        if not np.issubdtype(actions.dtype, np.integer):
            raise AgentError(f"{where}: plan actions have dtype {actions.dtype}, expected an integer dtype for {space}; "
                             f"use np.asarray(actions, dtype=np.int64).")
        low, high = int(space.start), int(space.start + space.n - 1)
        bad = (actions < low) | (actions > high)
        if bad.any():
            k = int(np.argmax(bad))
            raise AgentError(f"{where}: plan action {k} is {actions[k]}, outside {space} (expected {low}..{high}).")
    elif isinstance(space, gymnasium.spaces.Box):
        if not np.issubdtype(actions.dtype, np.floating):
            raise AgentError(f"{where}: plan actions have dtype {actions.dtype}, expected a floating dtype for {space}.")
        bad_steps = ~np.isfinite(actions).reshape(len(actions), -1).all(axis=1)
        if bad_steps.any():
            raise AgentError(f"{where}: plan action {int(np.argmax(bad_steps))} is NaN or infinite; every action must be finite.")
        out = ((actions < space.low) | (actions > space.high)).reshape(len(actions), -1).any(axis=1)
        if out.any():
            k = int(np.argmax(out))
            raise AgentError(f"{where}: plan action {k} = {actions[k]} lies outside the action space [{space.low.min()}, {space.high.max()}]; clip it.")
    if plan.observations is not None:
        _validate_predicted(plan.observations, task, len(actions), where)
    # Copies: the harness scores the plan after the agent has run on, and must not see it change.
    predicted = plan.observations
    if predicted is not None:
        predicted = {k: np.array(v) for k, v in predicted.items()} if isinstance(predicted, dict) else np.array(predicted)
    return Plan(actions=np.array(actions), observations=predicted)


def _validate_predicted(observations: Any, task: TaskSpec, horizon: int, where: str) -> None:
    space = task.observation_space
    pairs = []
    if isinstance(space, gymnasium.spaces.Dict):
        if not isinstance(observations, dict) or not observations:
            raise AgentError(f"{where}: plan observations must be a dict of (H, ...) arrays with keys from {list(space.spaces)}, got {type(observations).__name__}.")
        for key, value in observations.items():
            if key not in space.spaces:
                raise AgentError(f"{where}: plan observations have key {key!r}; the observation space has {list(space.spaces)}.")
            pairs.append((key, value, space.spaces[key]))
    else:
        pairs.append(("observations", observations, space))
    for key, value, sub in pairs:
        arr = np.asarray(value)
        if arr.shape != (horizon, *sub.shape):
            raise AgentError(f"{where}: plan {key} have shape {arr.shape}, expected {(horizon, *sub.shape)} (one per plan action).")
        if not np.issubdtype(arr.dtype, np.number) or not np.isfinite(arr).all():
            raise AgentError(f"{where}: plan {key} must be finite numbers (dtype {arr.dtype}).")


def _stack_history(context: Context, observations: list, actions: list) -> Context:
    """The context extended with the steps played so far (closed loop)."""
    if not actions:
        return context
    acts = np.concatenate([np.asarray(context.actions), np.asarray(actions, dtype=np.asarray(context.actions).dtype)])
    if isinstance(context.observations, dict):
        obs = {k: np.concatenate([np.asarray(v), np.stack([o[k] for o in observations])]) for k, v in context.observations.items()}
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


class _AgentFault(Exception):
    """An episode the agent spoiled: it raised, planned badly or sent an action the env refused."""


def _ask(loaded: LoadedAgent, task: TaskSpec, ctx: Context, current: Any, privileged: Privileged | None) -> Plan:
    """One planning call, validated; anything that goes wrong is the agent's fault."""
    goal = current["goal"] if task.has_goal else None
    try:
        if privileged is not None:
            plan = loaded.agent.plan_privileged(ctx, current, goal, privileged)
        else:
            plan = loaded.agent.plan(ctx, current, goal)
        return validate_plan(plan, task, loaded.name)
    except AgentError as e:
        raise _AgentFault(str(e)) from e
    except Exception as e:  # whatever the agent's own code raises
        raise _AgentFault(f"agent {loaded.name!r} raised {type(e).__name__}: {e}") from e


def run_episode(env: gymnasium.Env, loaded: LoadedAgent, task: TaskSpec, protocol: TaskProtocol,
                index: int, env_seed: int, run_seed: int, replan_every: int | None,
                env_kwargs: dict) -> EpisodeRecord:
    """Play one episode. A failure of the agent (it raised, planned badly, or sent an action the env
    refused) is recorded as a failed episode; an error of the env itself propagates."""
    obs, info = env.reset(seed=env_seed)
    info = dict(info)
    context = info.pop("context")
    state = info.pop("state", None)
    trace = EpisodeTrace(env_id=task.env_id, env_kwargs=env_kwargs, seed=env_seed, observations=[], actions=[],
                         rewards=[], reset_info=info, final_info=info, final_observation=obs)
    try:
        reset = getattr(loaded.agent, "reset", None)
        if callable(reset):
            try:
                reset(episode_agent_seed(run_seed, env_seed))
            except Exception as e:
                raise _AgentFault(f"agent {loaded.name!r}: reset(seed) raised {type(e).__name__}: {e}") from e
        done = False
        while not done:
            ctx = readonly_copy(_stack_history(context, trace.observations, trace.actions))
            privileged = None
            if loaded.privileged:
                privileged = Privileged(env_id=task.env_id, env_kwargs=dict(env_kwargs), seed=env_seed,
                                        state=readonly_copy(state) if state is not None else {})
            plan = _ask(loaded, task, ctx, readonly_copy(obs), privileged)
            trace.plans.append((len(trace.actions), plan))
            n = len(plan) if replan_every is None else min(replan_every, len(plan))
            for k in range(n):
                action = plan.actions[k]
                trace.observations.append(_copy_obs(obs))  # an env may reuse its buffers
                trace.actions.append(action)
                try:
                    obs, reward, terminated, truncated, step_info = env.step(_env_action(action, task.action_space))
                except InvalidAction as e:
                    raise _AgentFault(f"agent {loaded.name!r}: plan action {k} was refused by the env: {e}") from e
                trace.rewards.append(float(reward))
                trace.final_info, trace.final_observation = step_info, obs
                if terminated or truncated:
                    trace.terminated, trace.truncated, done = bool(terminated), bool(truncated), True
                    break
            if not done and (replan_every is None or n < replan_every):
                trace.plan_exhausted, done = True, True
                if protocol.full_plan:
                    raise _AgentFault(f"agent {loaded.name!r} on {task.env_id}: the plan ended after {len(trace.actions)} "
                                      f"of {task.horizon} steps; this task scores only complete plans of {task.horizon} actions.")
    except _AgentFault as fault:
        return EpisodeRecord(index=index, seed=env_seed, status="failed", metrics=protocol.failed_metrics(),
                             steps=len(trace.actions), reason=str(fault))
    return EpisodeRecord(index=index, seed=env_seed, status="ok", metrics=protocol.episode_metrics(trace),
                         steps=len(trace.actions))


def _run_chunk(config: ScoreConfig, items: list[tuple[int, int]], task: TaskSpec | None = None,
               loaded: LoadedAgent | None = None) -> list[EpisodeRecord]:
    """Score episodes `items` ((index, env seed) pairs) in this process (a fresh agent unless given)."""
    # A worker rebuilds these rather than unpickling them: a TaskSpec holds spaces and a spec whose
    # entry point may be a class that only the parent can import by name (a test's or plug-in's env).
    task = make_task_spec(config.env_id) if task is None else task
    loaded = load_agent(config.agent, task, config.checkpoint, config.seed) if loaded is None else loaded
    protocol = task_for(config.env_id)
    env_kwargs = scoring_env_kwargs(loaded.privileged)
    env = gymnasium.make(config.env_id, **env_kwargs)
    try:
        return [run_episode(env, loaded, task, protocol, i, s, config.seed, config.replan_every, env_kwargs)
                for i, s in items]
    finally:
        env.close()


def hardware() -> dict[str, Any]:
    """Where the run happened: platform, python, CPU count, and torch's version and device when the
    agent uses torch (imported it); the harness does not import torch itself for a numpy agent."""
    info: dict[str, Any] = {"platform": platform.platform(), "python": platform.python_version(),
                            "cpu_count": os.cpu_count(), "torch": None, "torch_device": None}
    if "torch" in sys.modules:
        torch = sys.modules["torch"]

        info["torch"] = torch.__version__
        info["torch_device"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "cpu"
    return info


def score(config: ScoreConfig) -> ScoreResult:
    """Score `config.agent` on `config.episodes` test episodes of `config.env_id`."""
    from pomdp_plan_bench.scoring.references import normalized_score

    start = time.perf_counter()
    if config.episodes < 1:
        raise InvalidEnvArgument(f"episodes={config.episodes}: score at least 1 episode.")
    if config.workers < 1:
        raise InvalidEnvArgument(f"workers={config.workers}: use 1 or more worker processes.")
    if config.replan_every is not None and config.replan_every < 1:
        raise InvalidEnvArgument(f"replan_every={config.replan_every}: re-plan every k >= 1 steps, or leave it unset for open loop.")
    spec = resolve_spec(config.env_id)
    config = dataclasses.replace(config, env_id=spec.id)  # workers need no module prefix
    check_test_split_unused(spec.id, config.dataset_id, config.cards_dir)
    check_dataset_version(spec.id, config.dataset_id, config.cards_dir)
    task = make_task_spec(spec.id)
    protocol = task_for(spec.id)
    # Fail fast on a bad agent string or checkpoint, before spawning workers.
    loaded = load_agent(config.agent, task, config.checkpoint, config.seed)
    # An agent may declare its loop (`replan_every = 1`: closed loop); a --replan-every given wins.
    declared = getattr(loaded.agent, "replan_every", None)
    if config.replan_every is None and declared is not None:
        if isinstance(declared, bool) or not isinstance(declared, (int, np.integer)) or declared < 1:
            raise AgentError(f"agent {config.agent!r} declares replan_every={declared!r}; declare an int >= 1 "
                             "(1: closed loop) or None (open loop).")
        config = dataclasses.replace(config, replan_every=int(declared))
    items = [(i, i) for i in range(config.episodes)]  # episode i: reset(seed=i), test map i
    workers = min(config.workers, len(items))
    if workers == 1:
        records = _run_chunk(config, items, task, loaded)
    else:
        chunks = [items[w::workers] for w in range(workers)]
        # fork keeps envs registered by the caller (plug-ins, tests) visible in the workers.
        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        del loaded  # each worker builds its own
        with multiprocessing.get_context(method).Pool(workers) as pool:
            parts = pool.starmap(_run_chunk, [(config, c) for c in chunks])
        records = sorted((r for part in parts for r in part), key=lambda r: r.index)
    summaries = {}
    for m in protocol.metrics:
        values = [r.metrics[m.name] for r in records if m.name in r.metrics]
        if values or not m.optional:
            summaries[m.name] = MetricSummary.of(values)
    primary = summaries[protocol.primary].mean
    return ScoreResult(
        env_id=spec.id, env_version=spec.version, env_kwargs={**spec.kwargs, **scoring_env_kwargs(False)},
        task=protocol.name, primary_metric=protocol.primary, agent=config.agent, label=config.label,
        checkpoint=str(config.checkpoint) if config.checkpoint else None,
        checkpoint_sha256=file_sha256(config.checkpoint) if config.checkpoint else None,
        dataset_id=config.dataset_id, seed=config.seed, episode_seeds=[s for _, s in items],
        replan_every=config.replan_every, metrics=summaries,
        normalized_score=normalized_score(spec.id, primary),
        episodes=records, failed=sum(r.status != "ok" for r in records),
        package_version=pomdp_plan_bench.__version__, wall_time_s=round(time.perf_counter() - start, 3),
        hardware=hardware(), metric_directions={m.name: m.higher_is_better for m in protocol.metrics},
    )


def format_table(result: ScoreResult) -> str:
    """A plain-text table of a result's metrics, for the terminal."""
    lines = [f"{result.agent} on {result.env_id} ({len(result.episodes)} episodes, {result.failed} failed)"]
    lines.append(f"{'metric':<16}{'mean':>12}{'stderr':>12}{'n':>6}")
    for name, s in result.metrics.items():
        lines.append(f"{name:<16}{s.mean:>12.4f}{s.stderr:>12.4f}{s.n:>6}")
    if result.normalized_score is not None:
        lines.append(f"normalized score ({result.primary_metric}): {result.normalized_score:.1f}")
    first_fail = next((r for r in result.episodes if r.status != "ok"), None)
    if first_fail is not None:
        lines.append(f"first failure (episode {first_fail.index}): {first_fail.reason}")
    return "\n".join(lines)


def score_to_file(config: ScoreConfig, out: str | Path | None) -> ScoreResult:
    """Score and, if `out` is given, write the JSON result there atomically."""
    result = score(config)
    if out is not None:
        result.write(Path(out))
    return result
