"""The scoring harness: play test episodes with an agent and summarize its metrics.

Episode i of the public protocol is the env made with ``split="test", mode="plan"`` and reset with
``seed=i`` (for the mazes, test map i); with a secret seed the episodes come from a hidden stream
(``scoring.secret``). Before each episode the agent's optional ``reset(seed)`` gets a seed derived
from (run seed, episode seed), so a run's numbers do not depend on how episodes are spread over
worker processes.

The agent runs in its own process (``scoring.agent_process``) and gets copies of the context,
observation and goal, and the task spec; the env, the task's metrics and the registry stay here.
Only the privileged reference oracle runs inside the harness. The jobs are split by module: plan
validation in ``protocol``, one episode in ``episodes``, the mean and standard error in
``aggregate``, the terminal table in ``report``, chunks run as Ray tasks in ``ray_executor``; this
module wires them into a run.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib.metadata
import multiprocessing
import os
import platform
import sys
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, cast

import gymnasium

import pomdp_plan_bench
from pomdp_plan_bench.errors import AgentError, InvalidEnvArgument, InvalidScoreConfig
from pomdp_plan_bench.fileio import file_sha256
from pomdp_plan_bench.ray_session import check_reachable, import_ray
from pomdp_plan_bench.scoring.agent_process import AgentClient, AgentFailure, Limits
from pomdp_plan_bench.scoring.aggregate import summarize
from pomdp_plan_bench.scoring.episodes import (
    InProcessPlanner,
    Planner,
    ProcessPlanner,
    episode_agent_seed,
    run_episode,
)
from pomdp_plan_bench.scoring.isolation import Isolation, check_agent_env, end_orphans, process_start_time
from pomdp_plan_bench.scoring.loading import (
    LoadedAgent,
    build_agent,
    check_checkpoint,
    load_agent,
    resolve_agent,
)
from pomdp_plan_bench.scoring.protocol import TaskSpec, declared_replan_every, validate_plan
from pomdp_plan_bench.scoring.provenance import check_provenance, checkpoint_provenance
from pomdp_plan_bench.scoring.ray_executor import EXECUTORS, run_on_ray
from pomdp_plan_bench.scoring.report import failure_summary, format_table
from pomdp_plan_bench.scoring.results import EpisodeRecord, ScoreResult, result_key
from pomdp_plan_bench.scoring.secret import read_secret, secret_digest, secret_episode_seeds
from pomdp_plan_bench.scoring.splits import SCORE_SPLIT
from pomdp_plan_bench.scoring.tasks import Task, resolve_spec, task_for

__all__ = [
    "ScoreConfig",
    "episode_agent_seed",
    "failure_summary",
    "format_table",
    "load_agent",
    "make_task_spec",
    "run_episode",
    "score",
    "score_to_file",
    "scoring_env_kwargs",
    "validate_plan",
]


@dataclass(frozen=True)
class ScoreConfig:
    """Everything that defines a scoring run (its JSON records all of it but the secret)."""

    env_id: str
    agent: str
    checkpoint: str | None = None
    episodes: int = 100
    seed: int = 0
    workers: int = 1  # parallel chunks of episodes: local processes, or Ray tasks with executor="ray"
    executor: str = "process"  # "process" (local worker processes) or "ray" (one Ray task per chunk)
    address: str | None = None  # Ray cluster address with executor="ray" (None: start a local Ray)
    replan_every: int | None = None  # None: the agent's declared `replan_every`, else open loop
    dataset_id: str | None = None
    cards_dir: str | None = None  # folder of dataset cards for the split check (default: datasets/)
    label: str | None = None  # leaderboard name, e.g. "SSM-POMDiffuser" (two checkpoints of one agent string differ)
    secret_seed: str | None = None  # hidden test episodes (else secret_seed_file, else $POMDP_BENCH_SECRET_SEED)
    secret_seed_file: str | None = None  # a file holding the secret ("-": stdin), so it is on no command line
    plan_timeout_s: float | None = Limits.plan_s
    episode_timeout_s: float | None = Limits.episode_s
    startup_timeout_s: float | None = Limits.startup_s
    agent_memory_mb: int | None = None
    allow_repeat: bool = False  # score more episodes than the public test split has distinct ones
    allow_other_env: bool = False  # score a checkpoint trained on another env id
    agent_command: tuple[str, ...] | None = None  # run this command as the agent process (any language)
    # the user the agent runs as when the harness is root (None: $POMDP_BENCH_AGENT_USER, else nobody);
    # "root" keeps root, recorded as the isolation level "root"
    agent_user: str | None = None
    agent_env: tuple[str, ...] = ()  # more environment variables the agent gets, by name (never a secret's)
    # False: run the agent in this process (quick checks while developing, the overhead benchmark); the
    # result records it (limits.isolated) and the leaderboard marks it "in-process". The CLI never does.
    isolate: bool = True

    @property
    def limits(self) -> Limits:
        """The agent process's limits."""
        return Limits(
            plan_s=self.plan_timeout_s,
            episode_s=self.episode_timeout_s,
            startup_s=self.startup_timeout_s,
            memory_mb=self.agent_memory_mb,
        )


# Kwargs that say how an episode is scored, not what the task is: kept out of TaskSpec.env_kwargs.
SCORING_ONLY_KWARGS = ("split", "mode", "expose_state")


def scoring_env_kwargs(privileged: bool) -> dict:
    """The scoring kwargs on top of the registered ones; hidden state only for a privileged agent."""
    kwargs: dict[str, Any] = {"split": SCORE_SPLIT, "mode": "plan"}
    if privileged:
        kwargs["expose_state"] = True
    return kwargs


def _registered_kwargs(spec: gymnasium.envs.registration.EnvSpec) -> dict:
    # A copy taken once per run: nothing done to the live registry later changes what is scored.
    return copy.deepcopy(dict(spec.kwargs))


def make_task_spec(env_id: str, env_kwargs: dict | None = None, *, scoring_kwargs: dict | None = None) -> TaskSpec:
    """Describe the task to an agent (spaces, horizon, family), closing the env used to read them.

    `env_kwargs` override the registered kwargs; `TaskSpec.env_kwargs` records them (they may change
    the task, as `subset_seed` does) but for `split`, `mode` and `expose_state`. `scoring_kwargs`
    (the harness's) go to the env only. With neither, the env is made as the harness scores it."""
    spec = resolve_spec(env_id)
    task = task_for(spec.id)
    if env_kwargs is None and scoring_kwargs is None:
        scoring_kwargs = scoring_env_kwargs(False)
    recorded = {**_registered_kwargs(spec), **(env_kwargs or {})}
    recorded = {k: v for k, v in recorded.items() if k not in SCORING_ONLY_KWARGS}
    kwargs = {**_registered_kwargs(spec), **(env_kwargs or {}), **(scoring_kwargs or {})}
    env = gymnasium.make(spec.id, **kwargs)
    try:
        obs_space = env.observation_space
        has_goal = isinstance(obs_space, gymnasium.spaces.Dict) and "goal" in obs_space.spaces
        return TaskSpec(
            env_id=spec.id,
            env_kwargs=recorded,
            observation_space=obs_space,
            action_space=env.action_space,
            horizon=int(task.plan_horizon(env)),
            has_goal=has_goal,
            family=task.name,
        )
    finally:
        env.close()


@dataclass(frozen=True)
class _Job:
    """What a worker needs to score its share of the episodes."""

    agent: str
    target: str
    privileged: bool
    checkpoint: str | None
    seed: int
    spec: TaskSpec
    env_kwargs: dict  # the full kwargs the scoring env is made with (registered + scoring)
    replan_every: int | None
    limits: Limits
    references: dict
    command: tuple[str, ...] | None
    isolate: bool
    agent_user: str | None
    agent_env: tuple[str, ...]
    secret: bool
    env_import: str  # the env id as given ("module:EnvId" imports a plug-in's envs in a Ray worker)


def _planner(job: _Job) -> Planner:
    if job.privileged or not job.isolate:
        ckpt = check_checkpoint(job.agent, job.checkpoint)
        built = build_agent(job.agent, job.target, job.spec, ckpt, job.seed)
        if job.privileged and not callable(getattr(built, "plan_privileged", None)):
            raise AgentError(
                f"reference agent {job.agent!r} opted into the privileged channel but has no plan_privileged method."
            )
        return InProcessPlanner(LoadedAgent(name=job.agent, agent=built, privileged=job.privileged))
    client = AgentClient(
        job.agent,
        job.target,
        job.spec,
        job.checkpoint,
        job.seed,
        job.limits,
        job.references,
        list(job.command) if job.command else None,
        job.agent_user,
        job.agent_env,
    )
    return ProcessPlanner(client)


def _warm_env(env_id: str, env_kwargs: dict, seed: int) -> None:
    """Reset a throwaway env once, so that the env's tables of this process (a maze size's training
    walls, the MNIST arrays, a PyBullet configuration) are built while the agent process imports (it
    was spawned first), not after it is ready. An error here is left to the episode that meets it."""
    try:
        env = gymnasium.make(env_id, **env_kwargs)
    except Exception:  # noqa: BLE001
        return
    try:
        env.reset(seed=seed)
    except Exception:  # noqa: BLE001
        pass
    finally:
        env.close()


def _run_chunk(job: _Job, items: list[tuple[int, int]], planner: Planner | None = None) -> list[EpisodeRecord]:
    """Score episodes `items` ((index, env seed) pairs) in this process (a fresh agent unless given)."""
    task = task_for(job.spec.env_id)
    planner = _planner(job) if planner is None else planner
    env = gymnasium.make(job.spec.env_id, **job.env_kwargs)
    try:
        return [
            run_episode(
                env,
                planner,
                job.spec,
                task,
                i,
                s,
                job.seed,
                job.replan_every,
                job.env_kwargs,
                job.limits,
                record_seed=-1 if job.secret else None,
            )
            for i, s in items
        ]
    finally:
        env.close()
        planner.close()


def _chunk_worker(job: _Job, items: list[tuple[int, int]], conn: Connection, parent: int) -> None:
    """A worker process: score `items`, send back the records (or the error that stopped them). It
    dies with the harness (SIGKILL, Linux), and its agents' supervisors then end their trees."""
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None).prctl(1, 9, 0, 0, 0)  # PR_SET_PDEATHSIG = 1, SIGKILL = 9
        if os.getppid() != parent:
            os._exit(1)  # the harness died before the signal was armed
    try:
        out: tuple[str, Any] = ("ok", _run_chunk(job, items))
    except BaseException as e:  # noqa: BLE001 (the harness re-raises it: an env error stops the run)
        out = ("error", e)
    try:
        conn.send(out)
    except Exception as e:  # noqa: BLE001 (an exception that does not pickle: send its text)
        conn.send(("error", RuntimeError(f"{type(out[1]).__name__}: {out[1]}; ({e})")))
    conn.close()


def _lost_chunk(job: _Job, items: list[tuple[int, int]], why: str) -> list[EpisodeRecord]:
    """The records of a chunk whose worker process died: every episode failed, with why."""
    task = task_for(job.spec.env_id)
    return [
        EpisodeRecord(
            index=i, seed=-1 if job.secret else s, status="failed", metrics=task.failed_metrics(), steps=0, reason=why
        )
        for i, s in items
    ]


def _run_local_chunks(
    job: _Job, chunks: list[list[tuple[int, int]]], first: Planner | None = None
) -> list[list[EpisodeRecord]]:
    """Each chunk in its own worker process; a worker that dies (killed, out of memory) before it
    sends its records fails its chunk's episodes with the reason, and the run goes on. With `first`
    (the agent the run started while it checked its inputs, already warm), the first chunk is
    played here on it while the workers play the rest, so no agent start-up is thrown away."""
    # fork keeps envs registered by the caller (plug-ins, tests) visible in the workers.
    method = "fork" if method_forks() else "spawn"
    ctx = cast(Any, multiprocessing.get_context(method))
    running = []
    try:
        for items in chunks[1:] if first is not None else chunks:
            receive, send = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_chunk_worker, args=(job, items, send, os.getpid()), daemon=True)
            proc.start()
            send.close()
            running.append((proc, receive, items, process_start_time(proc.pid)))
        parts = [_run_chunk(job, chunks[0], first)] if first is not None else []
        for proc, receive, items, started in running:
            try:
                status, value = receive.recv()
            except (EOFError, OSError):
                proc.join()
                # Its agent's supervisor came back to this process (a child subreaper) when the worker
                # died: end that tree now, so nothing of the run outlives it.
                end_orphans(started)
                how = (
                    f"was killed by signal {-proc.exitcode}"
                    if proc.exitcode is not None and proc.exitcode < 0
                    else f"exited with code {proc.exitcode}"
                )
                parts.append(
                    _lost_chunk(
                        job, items, f"the worker process scoring this chunk of episodes {how} before it finished."
                    )
                )
                continue
            proc.join()
            if status == "error":
                raise value
            parts.append(value)
        return parts
    finally:
        for proc, receive, _, _ in running:
            if proc.is_alive():
                proc.kill()
            proc.join()
            receive.close()


def method_forks() -> bool:
    """Whether local workers are forked (Linux, macOS): a forked worker never touches the pipes of the
    agent it inherits, so that agent can stay with the harness; a spawned worker needs none of it."""
    return "fork" in multiprocessing.get_all_start_methods()


def _run_remote_chunk(job: _Job, items: list[tuple[int, int]]) -> list[EpisodeRecord]:
    """`_run_chunk` in a fresh interpreter (a Ray worker), which registers the env's module first."""
    try:
        resolve_spec(job.env_import)
    except InvalidEnvArgument as e:
        raise InvalidEnvArgument(
            f"in a Ray worker: {e} An env registered only in the harness's process cannot be "
            "made there: register it on import of a module and score 'module:EnvId'."
        ) from None
    return _run_chunk(job, items)


def hardware() -> dict[str, Any]:
    """Where the run happened: platform, python, CPU count, the installed torch's version (the agent
    process imports it; the harness need not), and its device when the harness imported torch."""
    info: dict[str, Any] = {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "torch": None,
        "torch_device": None,
    }
    try:
        info["torch"] = importlib.metadata.version("torch")
    except importlib.metadata.PackageNotFoundError:
        pass
    if "torch" in sys.modules:
        torch = sys.modules["torch"]

        info["torch"] = torch.__version__
        info["torch_device"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "cpu"
    return info


MAX_EPISODES, MAX_WORKERS, MAX_MEMORY_MB = 10_000_000, 4096, 1 << 30  # bounds on numbers a user types


def _check_settings(config: ScoreConfig) -> None:
    if not 1 <= config.episodes <= MAX_EPISODES:
        raise InvalidScoreConfig(f"episodes={config.episodes}: score 1 to {MAX_EPISODES:,} episodes.")
    if not 1 <= config.workers <= MAX_WORKERS:
        raise InvalidScoreConfig(f"workers={config.workers}: use 1 to {MAX_WORKERS} worker processes.")
    if config.executor not in EXECUTORS:
        raise InvalidScoreConfig(f"executor={config.executor!r}: use one of {', '.join(EXECUTORS)}.")
    if config.address is not None and config.executor != "ray":
        raise InvalidScoreConfig(
            f"address={config.address!r} is a Ray cluster address: add --executor ray (executor='ray')."
        )
    if config.replan_every is not None and config.replan_every < 1:
        raise InvalidScoreConfig(
            f"replan_every={config.replan_every}: re-plan every k >= 1 steps, or leave it unset for open loop."
        )
    for name in ("plan_timeout_s", "episode_timeout_s", "startup_timeout_s"):
        value = getattr(config, name)
        if value is not None and not value > 0:
            raise InvalidScoreConfig(f"{name}={value}: a time limit must be > 0 seconds (or None for none).")
    check_label(config.agent, config.label, bool(config.agent_command))
    check_agent_env(tuple(config.agent_env))
    if config.agent_memory_mb is not None and not 64 <= config.agent_memory_mb <= MAX_MEMORY_MB:
        raise InvalidScoreConfig(
            f"agent_memory_mb={config.agent_memory_mb}: give the agent 64 to {MAX_MEMORY_MB:,} MB (or no limit)."
        )


def check_label(agent: str, label: str | None, command: bool) -> None:
    """Refuse a leaderboard name that is a reference agent's unless the run is that reference agent."""
    from pomdp_plan_bench.agents import REFERENCE_AGENTS

    reserved = {name.casefold() for name in REFERENCE_AGENTS}
    for what, name in (("label", label), ("agent", agent if command else None)):
        if name is not None and " ".join(name.split()).casefold() in reserved and (what == "agent" or label != agent):
            raise InvalidScoreConfig(
                f"{what} {name!r} is the name of a reference agent ({', '.join(REFERENCE_AGENTS)}); the leaderboard "
                f"keeps these names for the reference agents themselves: pass another --label."
            )


def _episode_seeds(config: ScoreConfig, task: Task, spec_id: str, env_kwargs: dict, secret: str | None) -> list[int]:
    public = task.public_test_episodes(env_kwargs)
    if secret is not None:
        return secret_episode_seeds(secret, config.episodes, task, spec_id, env_kwargs, public or 0)
    if public is not None and config.episodes > public and not config.allow_repeat:
        raise InvalidScoreConfig(
            f"episodes={config.episodes}, but the public test split of {spec_id} holds {public} distinct episodes "
            f"(episode i uses test map / configuration i % {public}); score at most {public}, pass --allow-repeat to "
            f"reuse them with other starts, or use --secret-seed for fresh ones."
        )
    return list(range(config.episodes))


def score(config: ScoreConfig) -> ScoreResult:
    """Score `config.agent` on `config.episodes` test episodes of `config.env_id`."""
    start = time.perf_counter()
    _check_settings(config)
    if config.executor == "ray":
        import_ray()  # a missing Ray or a wrong address fails before any agent starts
        if config.address:
            check_reachable(config.address)
    env_import = config.env_id
    spec = resolve_spec(config.env_id)
    task = task_for(spec.id)
    if config.agent_command:  # the command is the agent; --agent only names it
        target, privileged = config.agent, False
    else:
        target, privileged = resolve_agent(config.agent, task)
    early = None
    if config.isolate and not privileged:
        # Spawned first: the interpreter starts and imports while the harness checks and prepares the run.
        early = AgentClient(
            config.agent,
            target,
            None,
            config.checkpoint,
            config.seed,
            config.limits,
            command=list(config.agent_command) if config.agent_command else None,
            agent_user=config.agent_user,
            agent_env=tuple(config.agent_env),
        )
        early.spawn()
    try:
        return _score(config, start, env_import, spec, task, target, privileged, early)
    except BaseException:
        if early is not None:
            early.kill()
        raise


def _score(
    config: ScoreConfig,
    start: float,
    env_import: str,
    spec: gymnasium.envs.registration.EnvSpec,
    task: Task,
    target: str,
    privileged: bool,
    early: AgentClient | None,
) -> ScoreResult:
    from pomdp_plan_bench.scoring.references import normalized_score

    secret = read_secret(config.secret_seed, config.secret_seed_file)
    # Provenance: the checkpoint's own training datasets are checked, with or without --dataset-id.
    named = [config.dataset_id] if config.dataset_id else []
    if config.checkpoint is not None:
        check_checkpoint(config.agent, config.checkpoint)
        named = list(checkpoint_provenance(config.checkpoint).datasets) + named
    dataset_ids = check_provenance(spec.id, named, config.cards_dir, config.allow_other_env)
    registered = _registered_kwargs(spec)
    scoring = scoring_env_kwargs(privileged)
    if secret is not None:
        scoring = task.secret_env_kwargs(scoring)
    env_kwargs = {**registered, **scoring}
    seeds = _episode_seeds(config, task, spec.id, env_kwargs, secret)
    agent_spec = make_task_spec(spec.id, scoring_kwargs=scoring)
    references = {role: ref for role in ("context-oracle", "memoryless", "walker") if (ref := task.reference(role))}
    job = _Job(
        agent=config.agent,
        target=target,
        privileged=privileged,
        checkpoint=config.checkpoint,
        seed=config.seed,
        spec=agent_spec,
        env_kwargs=env_kwargs,
        replan_every=config.replan_every,
        limits=config.limits,
        references=references,
        command=tuple(config.agent_command) if config.agent_command else None,
        isolate=config.isolate,
        agent_user=config.agent_user,
        agent_env=tuple(config.agent_env),
        secret=secret is not None,
        env_import=env_import,
    )
    items = list(enumerate(seeds))
    workers = min(config.workers, len(items))
    if items and config.executor != "ray" and (workers == 1 or method_forks()):
        _warm_env(spec.id, env_kwargs, seeds[0])  # this process (or its forks) plays the episodes
    # Fail fast on a bad agent string, factory or checkpoint, before any episode (and learn what the
    # agent declares about re-planning).
    if early is not None:
        early.task, early.references = agent_spec, references
        planner: Planner = ProcessPlanner(early)
    else:
        planner = _planner(job)
    try:
        if isinstance(planner, ProcessPlanner):
            planner.client.start()
            declared = planner.client.declared_replan_every
        else:
            agent = cast(InProcessPlanner, planner).loaded.agent
            declared = declared_replan_every(getattr(agent, "replan_every", None), config.agent)
    except AgentFailure as e:
        planner.close()
        raise AgentError(e.reason) from None
    if config.replan_every is None and declared is not None:
        job = dataclasses.replace(job, replan_every=declared)
    isolation = (
        (planner.client.isolation or Isolation("process"))
        if isinstance(planner, ProcessPlanner)
        else Isolation("in-process")
    )
    # Episode i goes to chunk i % workers whatever runs the chunks; the records are put back in order.
    chunks = [items[w::workers] for w in range(workers)]
    if config.executor == "ray":
        planner.close()  # each Ray task starts its own agent, on whichever node runs it
        parts = run_on_ray(_run_remote_chunk, job, chunks, config.address)
    elif workers == 1:
        parts = [_run_chunk(job, items, planner)]
    elif isinstance(planner, ProcessPlanner) and method_forks():
        parts = _run_local_chunks(job, chunks, planner)  # the warm agent plays the first chunk here
    else:
        planner.close()  # each worker starts its own
        parts = _run_local_chunks(job, chunks)
    records = sorted((r for part in parts for r in part), key=lambda r: r.index)
    summaries = summarize((r.metrics for r in records), task.metrics)
    primary = summaries[task.primary].mean
    result_kwargs = {k: v for k, v in env_kwargs.items() if k != "expose_state"}
    return ScoreResult(
        env_id=spec.id,
        env_version=spec.version,
        env_kwargs=result_kwargs,
        task=task.name,
        primary_metric=task.primary,
        agent=config.agent,
        label=config.label,
        checkpoint=str(config.checkpoint) if config.checkpoint else None,
        checkpoint_sha256=file_sha256(config.checkpoint) if config.checkpoint else None,
        dataset_id=", ".join(dataset_ids) if dataset_ids else None,
        seed=config.seed,
        episode_seeds=None if secret is not None else seeds,
        replan_every=job.replan_every,
        metrics=summaries,
        normalized_score=normalized_score(spec.id, primary),
        episodes=records,
        failed=sum(r.status != "ok" for r in records),
        package_version=pomdp_plan_bench.__version__,
        wall_time_s=round(time.perf_counter() - start, 3),
        hardware=hardware(),
        metric_directions={m.name: m.higher_is_better for m in task.metrics},
        protocol="secret" if secret is not None else "public-test",
        secret_sha256=secret_digest(secret) if secret is not None else None,
        env_import=env_import if ":" in env_import else None,
        task_title=task.title or task.name,
        metric_labels={m.name: m.label for m in task.metrics},
        limits=dataclasses.asdict(config.limits)
        | {"isolated": bool(config.isolate and not privileged), "isolation": isolation.level}
        | ({"isolation_note": isolation.why} if isolation.why else {}),
    )


def score_to_file(config: ScoreConfig, out: str | Path | None) -> ScoreResult:
    """Score and, if `out` is given, write the JSON result there atomically (checked before scoring)."""
    if out is not None and Path(out).is_dir():
        from pomdp_plan_bench.errors import DataSourceError

        raise DataSourceError(f"--out {out} is a directory; name a file, e.g. {Path(out) / 'result.json'}.")
    if out is not None:
        result_key()  # an unreadable key file fails before the run, not after it
    result = score(config)
    if out is not None:
        result.write(Path(out))
    return result
