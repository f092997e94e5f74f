"""`pomdp-bench collect`: build a Minari dataset from its card, in shards, resumably, byte-reproducibly.

How a build runs:

1. The card fixes the shards: shard k holds episodes [k*shard_size, (k+1)*shard_size), episode i
   reset with seed `card.seed + i`. Workers only decide *who* builds a shard, never what is in it.
2. Each shard is written to `<root>/<namespace>/.<name>-vN.partial/shards/shard-KKKKK.hdf5.PID.tmp`
   and renamed when complete, so a finished shard on disk is always whole. The `.partial` folder
   is hidden, so Minari never lists it as a dataset. (`.tmp` names carry the writer's pid.)
3. When every shard exists, the episodes are copied in order into `.partial/dataset/data/`
   (main_data.hdf5, then metadata.json), and that folder is renamed to the dataset's path. A
   dataset path therefore exists only for a complete dataset.

An interrupted build (Ctrl-C, kill) leaves the finished shards; the next call with the same card
reuses them (the `.partial/build.json` fingerprint must match the card, else they are discarded).
"""
from __future__ import annotations

import importlib
import json
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, replace
from multiprocessing import get_context
from pathlib import Path

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec

from pomdp_plan_bench.data.cards import (
    FORMAT_VERSION,
    DatasetCard,
    update_card_checksum,
)
from pomdp_plan_bench.data.episodes import rollout
from pomdp_plan_bench.data.stats import ShardStats
from pomdp_plan_bench.data.storage import (
    MAIN_FILE,
    file_sha256,
    merge_shards,
    open_h5,
    space_json,
    write_episode,
    write_metadata,
)
from pomdp_plan_bench.errors import DatasetExistsError, InvalidEnvArgument
from pomdp_plan_bench.experts.base import Expert, make_expert

EXECUTORS: tuple[str, ...] = ("process", "ray")

@dataclass(frozen=True)
class CollectResult:
    """What a build produced."""

    dataset_id: str
    path: Path  # the dataset's folder (holding data/)
    num_episodes: int
    num_steps: int
    sha256: str  # of data/main_data.hdf5
    size_bytes: int
    seconds: float
    shards_built: int  # shards built by this call (the rest were reused from an interrupted build)
    shards_reused: int
    matches_card: bool | None  # None when the card has no canonical checksum yet
    card_updated: bool

    @property
    def steps_per_second(self) -> float:
        return self.num_steps / max(self.seconds, 1e-9)


@dataclass(frozen=True)
class ShardResult:
    shard: int
    num_steps: int
    seconds: float


def datasets_root() -> Path:
    """$MINARI_DATASETS_PATH, else ~/.minari/datasets (Minari's own rule)."""
    from minari.storage.datasets_root_dir import get_dataset_path

    return Path(get_dataset_path())


def dataset_dir(dataset_id: str) -> Path:
    """The folder Minari loads `dataset_id` from (it holds data/)."""
    return datasets_root() / dataset_id


def _partial_dir(dataset_id: str) -> Path:
    path = dataset_dir(dataset_id)
    return path.parent / f".{path.name}.partial"


def collection_spec(card: DatasetCard) -> EnvSpec:
    """The env the dataset is collected in: the card's kwargs, mode='explore', hidden state exposed."""
    spec = gym.spec(card.env_id)
    return replace(spec, kwargs={**spec.kwargs, **card.env_kwargs, "mode": "explore", "expose_state": True})


def eval_spec(card: DatasetCard) -> EnvSpec:
    """The env a policy trained on the dataset is evaluated in (plan mode, the card's eval kwargs)."""
    spec = gym.spec(card.env_id)
    return replace(spec, kwargs={**spec.kwargs, **card.eval_env_kwargs})


def _expert_for(card: DatasetCard, env: gym.Env) -> Expert:
    if card.expert == "default":
        return make_expert(env)
    module, _, name = card.expert.partition(":")
    return getattr(importlib.import_module(module), name)()


def build_shard(card: DatasetCard, spec: EnvSpec, shard: int, out: Path) -> ShardResult:
    """Collect shard `shard` of `card` into the HDF5 file `out` (written as out.tmp, then renamed).

    This is the one function every executor runs; its output depends only on (card, shard).
    """
    start = time.perf_counter()
    out = Path(out)
    # The pid in the name: a worker orphaned by a killed build never writes into the file a resumed build writes.
    tmp = out.with_name(f"{out.name}.{os.getpid()}.tmp")
    env = gym.make(spec, disable_env_checker=True)
    stats, steps = None, 0
    try:
        expert = _expert_for(card, env)
        with open_h5(tmp, "w") as f:
            for i in card.shard_range(shard):  # one episode in memory at a time
                episode = rollout(env, expert, card.episode_seed(i), card.episode_length)
                if card.state_keys:
                    missing = set(card.state_keys) - set(episode.state)
                    if missing:
                        raise InvalidEnvArgument(f"card {card.name}: state_keys {sorted(missing)} are not in the env's "
                                                 f"info['state'] (it has {sorted(episode.state)}); fix state_keys.")
                    episode.state = {k: episode.state[k] for k in card.state_keys}
                write_episode(f, i, episode, card.compression)
                s = ShardStats.of_episodes([episode], env.observation_space, env.action_space)
                stats = s if stats is None else stats.merge(s)
                steps += episode.num_steps
            # Root attrs are not copied by the merge (only episode groups are), so they stay out of the dataset.
            f.attrs["shard"] = shard
            f.attrs["stats"] = json.dumps(stats.to_json())  # type: ignore[union-attr]
    finally:
        env.close()
    os.replace(tmp, out)
    return ShardResult(shard, steps, time.perf_counter() - start)


def _build_shard_bytes(card: DatasetCard, spec: EnvSpec, shard: int) -> tuple[ShardResult, bytes]:
    """Build a shard in a local temporary folder and return its bytes (for workers on other machines)."""
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "shard.hdf5"
        result = build_shard(card, spec, shard, out)
        return result, out.read_bytes()


def _fingerprint(card: DatasetCard, spec: EnvSpec) -> dict:
    fields = asdict(card)
    for key in ("name", "path", "sha256", "size_bytes", "description"):
        fields.pop(key)
    # Round-tripped through JSON so it compares equal to the build.json it is checked against.
    return json.loads(json.dumps({"format_version": FORMAT_VERSION, "card": fields, "env_spec": spec.to_json()}))


def _shard_path(partial: Path, shard: int) -> Path:
    return partial / "shards" / f"shard-{shard:05d}.hdf5"


def _metadata(card: DatasetCard, spec: EnvSpec, env: gym.Env, num_episodes: int, num_steps: int,
              sha256: str, size_bytes: int, stats: ShardStats) -> dict:
    import minari

    return {
        "dataset_id": card.dataset_id,
        "code_permalink": card.code_permalink,
        "author": [card.author],
        "author_email": [card.author_email] if card.author_email else [],
        "algorithm_name": card.algorithm_name or f"scripted expert ({card.expert})",
        "description": card.description,
        "minari_version": minari.__version__,
        "eval_env_spec": eval_spec(card).to_json(),
        "total_episodes": num_episodes,
        "total_steps": num_steps,
        "data_format": "hdf5",
        "jpeg_encoding": False,
        "observation_space": space_json(env.observation_space),
        "action_space": space_json(env.action_space),
        "env_spec": spec.to_json(),
        "dataset_size": round(size_bytes / 1e6, 1),
        "pomdp_plan_bench": {
            "card": card.name,
            "format_version": FORMAT_VERSION,
            "env_id": card.env_id,
            "env_version": card.env_version,
            "split": card.split,
            "seed": card.seed,
            "episode_length": card.episode_length,
            "shard_size": card.shard_size,
            "compression": card.compression,
            "layout_key": card.layout_key,
            "checksum": {"algorithm": "sha256", "file": f"data/{MAIN_FILE}", "sha256": sha256, "size_bytes": size_bytes},
            "normalization": stats.summary(),
        },
    }


def _ensure_namespace(dataset_id: str) -> None:
    from minari.dataset.minari_dataset import parse_dataset_id
    from minari.namespace import create_namespace, list_local_namespaces

    namespace = parse_dataset_id(dataset_id)[0]
    if namespace is not None and namespace not in list_local_namespaces():
        create_namespace(namespace)


def _run_shards(card: DatasetCard, spec: EnvSpec, partial: Path, todo: list[int], workers: int, executor: str,
                address: str | None, on_done: Callable[[ShardResult], None]) -> None:
    if executor == "ray":
        _run_shards_ray(card, spec, partial, todo, workers, address, on_done)
        return
    if workers == 1:
        for shard in todo:
            on_done(build_shard(card, spec, shard, _shard_path(partial, shard)))
        return
    # fork: children inherit the parent's gymnasium registry (test envs included) and start at once.
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("fork")) as pool:
        pending: set[Future] = {pool.submit(build_shard, card, spec, s, _shard_path(partial, s)) for s in todo}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    on_done(future.result())
        except BaseException:
            for future in pending:
                future.cancel()
            raise


def _run_shards_ray(card: DatasetCard, spec: EnvSpec, partial: Path, todo: list[int], workers: int,
                    address: str | None, on_done: Callable[[ShardResult], None]) -> None:
    try:
        import ray
    except ImportError:
        raise InvalidEnvArgument("executor='ray' needs Ray: pip install 'pomdp-plan-bench[ray]'.") from None
    if not ray.is_initialized():
        if address:  # an existing cluster: it decides its own resources
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(_build_shard_bytes)
    refs = {remote.remote(card, spec, s): s for s in todo}
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        result, data = ray.get(done[0])
        out = _shard_path(partial, result.shard)
        tmp = out.with_name(f"{out.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, out)
        on_done(result)


def collect(card: DatasetCard, workers: int = 1, overwrite: bool = False, executor: str = "process",
            address: str | None = None, update_card: bool = False, progress: bool | None = None) -> CollectResult:
    """Build `card`'s dataset under $MINARI_DATASETS_PATH; see the module docstring for how.

    workers: parallel shard builders; the bytes do not depend on it.
    overwrite: replace an existing dataset of the same id (else DatasetExistsError).
    executor: "process" (local processes) or "ray" (`address` of a Ray cluster, local if None).
    update_card: write the build's checksum and size into the card's [canonical] table.
    progress: a tqdm bar (steps/s, ETA); None shows it only on a terminal.
    """
    if workers < 1:
        raise InvalidEnvArgument(f"workers={workers} must be >= 1.")
    if executor not in EXECUTORS:
        raise InvalidEnvArgument(f"executor={executor!r} is not one of {EXECUTORS}.")
    target = dataset_dir(card.dataset_id)
    if target.exists() and not overwrite:
        raise DatasetExistsError(
            f"dataset {card.dataset_id} already exists at {target}; pass --overwrite (overwrite=True) to rebuild it, "
            f"or check it with `pomdp-bench datasets verify {card.name}`.")
    start = time.perf_counter()
    spec = collection_spec(card)
    partial = _partial_dir(card.dataset_id)
    fingerprint = _fingerprint(card, spec)
    build_json = partial / "build.json"
    if partial.exists() and (not build_json.exists() or json.loads(build_json.read_text()) != fingerprint):
        shutil.rmtree(partial)  # left by a build of another card version: its shards are not ours
    (partial / "shards").mkdir(parents=True, exist_ok=True)
    if not build_json.exists():
        tmp = build_json.with_name("build.json.tmp")
        tmp.write_text(json.dumps(fingerprint))
        os.replace(tmp, build_json)

    todo = [s for s in range(card.num_shards) if not _shard_path(partial, s).exists()]
    reused = card.num_shards - len(todo)
    show = sys.stderr.isatty() if progress is None else progress
    from tqdm import tqdm

    total_steps = card.num_episodes * card.episode_length
    # ncols: a terminal that reports 0 columns (a pty without a size) would get an empty bar.
    bar = tqdm(total=total_steps, unit="step", unit_scale=True, desc=card.name, disable=not show,
               ncols=min(shutil.get_terminal_size((100, 20)).columns, 120))
    bar.update(sum(len(card.shard_range(s)) for s in range(card.num_shards) if s not in todo) * card.episode_length)
    try:
        _run_shards(card, spec, partial, todo, workers, executor, address,
                    lambda r: bar.update(len(card.shard_range(r.shard)) * card.episode_length))
    finally:
        bar.close()

    result = _assemble(card, spec, partial, target, overwrite)
    seconds = time.perf_counter() - start
    sha256, size_bytes, num_episodes, num_steps = result
    matches = None if not card.sha256 else (card.sha256 == sha256 and card.size_bytes == size_bytes)
    if update_card:
        update_card_checksum(card, sha256, size_bytes)
    return CollectResult(card.dataset_id, target, num_episodes, num_steps, sha256, size_bytes, seconds,
                         len(todo), reused, matches, update_card)


def _assemble(card: DatasetCard, spec: EnvSpec, partial: Path, target: Path, overwrite: bool) -> tuple[str, int, int, int]:
    shard_files = [_shard_path(partial, s) for s in range(card.num_shards)]
    stats = None
    num_steps = 0
    for path in shard_files:
        with open_h5(path, "r") as f:
            s = ShardStats.from_json(json.loads(f.attrs["stats"]))
            num_steps += int(sum(int(f[g].attrs["total_steps"]) for g in f))
        stats = s if stats is None else stats.merge(s)
    assembled = partial / "dataset"
    if assembled.exists():
        shutil.rmtree(assembled)
    data_dir = assembled / "data"
    data_dir.mkdir(parents=True)
    main = data_dir / MAIN_FILE
    tmp_main = data_dir / (MAIN_FILE + ".tmp")
    num_episodes = merge_shards(shard_files, tmp_main)
    os.replace(tmp_main, main)
    sha256, size_bytes = file_sha256(main), main.stat().st_size
    env = gym.make(spec, disable_env_checker=True)
    try:
        write_metadata(data_dir, _metadata(card, spec, env, num_episodes, num_steps, sha256, size_bytes, stats))  # type: ignore[arg-type]
    finally:
        env.close()
    _ensure_namespace(card.dataset_id)
    old = None
    if target.exists():
        if not overwrite:  # created by someone else while we were building
            raise DatasetExistsError(f"dataset {card.dataset_id} appeared at {target} during the build; pass --overwrite to replace it.")
        old = target.parent / f".{target.name}.old-{os.getpid()}"
        os.replace(target, old)
    target.parent.mkdir(parents=True, exist_ok=True)
    os.replace(assembled, target)
    if old is not None:
        shutil.rmtree(old)
    shutil.rmtree(partial)
    return sha256, size_bytes, num_episodes, num_steps
