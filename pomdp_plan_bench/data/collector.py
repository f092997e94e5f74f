"""`pomdp-bench collect`: build a Minari dataset from its card, in shards, resumably, byte-reproducibly.

How a build runs:

1. The card fixes the shards: shard k holds episodes [k*shard_size, (k+1)*shard_size), episode i
   reset with seed `card.seed + i`. Workers only decide *who* builds a shard, never what is in it.
2. Each shard is written to a temporary file beside `<root>/<namespace>/.<name>-vN.partial/shards/shard-KKKKK.hdf5`
   (`pomdp_plan_bench.fileio.atomic_path`: a hidden name ending in `.tmp`, unique to the writer)
   and renamed when complete, so a finished shard on disk is always whole. The `.partial` folder
   is hidden, so Minari never lists it as a dataset.
3. When every shard exists, the episodes are copied in order into `.partial/dataset/data/`
   (main_data.hdf5, then metadata.json), and that folder is renamed to the dataset's path. A
   dataset path therefore exists only for a complete dataset.

An interrupted build (Ctrl-C, kill) leaves the finished shards; the next call with the same card
reuses them (the `.partial/build.json` fingerprint must match the card, else they are discarded).

Concurrency: a build holds the dataset id's lock (`data/lock.py`) from start to publish, so a
second build of the same id fails at once with DatasetBusyError (or waits, with `wait=True`).
The merged file is checked (episode count and steps against the card and the shards) before it is
published, and an existing dataset is swapped out in one atomic rename where the system allows.
Pool workers die with the build: they ask the kernel for SIGKILL when their parent dies, and watch
their parent's pid where the kernel cannot. With executor="ray", a local Ray the build starts dies
with it too (`pomdp_plan_bench.ray_session`).
"""

from __future__ import annotations

import ctypes
import errno
import importlib
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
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
from pomdp_plan_bench.data.lock import close_inherited_locks, dataset_lock, publish
from pomdp_plan_bench.data.stats import ShardStats
from pomdp_plan_bench.data.storage import (
    MAIN_FILE,
    merge_shards,
    open_h5,
    space_json,
    write_episode,
    write_metadata,
)
from pomdp_plan_bench.errors import (
    DatasetCardError,
    DatasetExistsError,
    DatasetVerificationError,
    DatasetWriteError,
    InvalidDataArgument,
    PomdpBenchError,
)
from pomdp_plan_bench.experts.base import Expert, make_expert
from pomdp_plan_bench.fileio import atomic_path, atomic_write_bytes, atomic_write_text, file_sha256
from pomdp_plan_bench.ray_session import cancel, check_reachable, import_ray, ray_session, task_errors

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

    try:
        return Path(get_dataset_path())  # creates the folder
    except OSError as e:
        why = "it is not a folder" if os.path.exists(datasets_root_hint()) else e.strerror or str(e)
        raise DatasetWriteError(
            f"the datasets folder {datasets_root_hint()} cannot be used ({why}); point "
            "$MINARI_DATASETS_PATH at a folder you can write."
        ) from None


def datasets_root_hint() -> str:
    """The datasets folder as configured, without creating it (for messages)."""
    return os.environ.get("MINARI_DATASETS_PATH") or str(Path("~/.minari/datasets").expanduser())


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
    try:
        return getattr(importlib.import_module(module), name)()
    except (ImportError, AttributeError, TypeError) as e:
        raise DatasetCardError(
            f"card {card.path}: expert={card.expert!r} cannot be made ({type(e).__name__}: {e}); "
            "name an importable 'module:Class' whose constructor takes no arguments."
        ) from None


def make_collection_env(card: DatasetCard) -> gym.Env:
    """The card's collection env; DatasetCardError naming the card if its kwargs cannot make it."""
    try:
        return gym.make(collection_spec(card), disable_env_checker=True)
    except PomdpBenchError:
        raise
    except Exception as e:  # noqa: BLE001 — any failure here is the card's kwargs; say so in one line
        raise DatasetCardError(
            f"card {card.path}: the collection env {card.env_id} with env_kwargs={card.env_kwargs} "
            f"cannot be made ({type(e).__name__}: {e}); fix [env_kwargs]."
        ) from None


def _check_env_and_expert(card: DatasetCard) -> None:
    """Make the collection env and its expert once, so a bad card fails before any work, with its name."""
    env = make_collection_env(card)
    try:
        _expert_for(card, env)
    finally:
        env.close()


def _die_with_parent(parent: int) -> None:
    """Pool initializer: exit when the build's process dies, however it dies; drop its lock copies."""
    close_inherited_locks()
    if sys.platform.startswith("linux"):
        try:
            pr_set_pdeathsig = 1
            ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent died before the request above took effect
        os._exit(1)

    def watch() -> None:  # where prctl is missing (not Linux), poll the parent
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="watch-parent").start()


def build_shard(card: DatasetCard, spec: EnvSpec, shard: int, out: Path) -> ShardResult:
    """Collect shard `shard` of `card` into the HDF5 file `out` (written atomically: a temporary file, then renamed).

    This is the one function every executor runs; its output depends only on (card, shard).
    """
    start = time.perf_counter()
    out = Path(out)
    env = gym.make(spec, disable_env_checker=True)
    stats, steps = None, 0
    # The temporary name is unique per write: a worker orphaned by a killed build never writes into
    # the file a resumed build writes.
    try:
        expert = _expert_for(card, env)
        with atomic_path(out) as tmp, open_h5(tmp, "w") as f:
            for i in card.shard_range(shard):  # one episode in memory at a time
                episode = rollout(env, expert, card.episode_seed(i), card.episode_length)
                if card.state_keys:
                    missing = set(card.state_keys) - set(episode.state)
                    if missing:
                        raise DatasetCardError(
                            f"card {card.name}: state_keys {sorted(missing)} are not in the env's "
                            f"info['state'] (it has {sorted(episode.state)}); fix state_keys."
                        )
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


def minari_description(card: DatasetCard) -> str:
    """The dataset's description in its Minari metadata: the card's, then how the dataset is obtained.

    Minari 0.5's `minari show` prints a "Download: minari download ID" row for every dataset, made
    from the id alone (no metadata field turns it off or changes it). These datasets are built,
    never served, so the description, which `show` prints above that row, says how to build one.
    """
    how = (
        f"Built locally, not downloadable: `pomdp-bench collect {card.name}` builds it from its card "
        "(the Download row below does not apply)."
    )
    return f"{card.description}\n\n{how}" if card.description else how


def _metadata(
    card: DatasetCard,
    spec: EnvSpec,
    env: gym.Env,
    num_episodes: int,
    num_steps: int,
    sha256: str,
    size_bytes: int,
    stats: ShardStats,
) -> dict:
    import minari

    return {
        "dataset_id": card.dataset_id,
        "code_permalink": card.code_permalink,
        "author": [card.author],
        "author_email": [card.author_email] if card.author_email else [],
        "algorithm_name": card.algorithm_name or f"scripted expert ({card.expert})",
        "description": minari_description(card),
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
            "checksum": {
                "algorithm": "sha256",
                "file": f"data/{MAIN_FILE}",
                "sha256": sha256,
                "size_bytes": size_bytes,
            },
            "normalization": stats.summary(),
        },
    }


def _ensure_namespace(dataset_id: str) -> None:
    from minari.dataset.minari_dataset import parse_dataset_id
    from minari.namespace import create_namespace, list_local_namespaces

    namespace = parse_dataset_id(dataset_id)[0]
    if namespace is not None and namespace not in list_local_namespaces():
        create_namespace(namespace)


def _run_shards(
    card: DatasetCard,
    spec: EnvSpec,
    partial: Path,
    todo: list[int],
    workers: int,
    executor: str,
    address: str | None,
    on_done: Callable[[ShardResult], None],
) -> None:
    if executor == "ray":
        _run_shards_ray(card, spec, partial, todo, workers, address, on_done)
        return
    if workers == 1:
        for shard in todo:
            on_done(build_shard(card, spec, shard, _shard_path(partial, shard)))
        return
    # fork: children inherit the parent's gymnasium registry (test envs included) and start at once.
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=get_context("fork"), initializer=_die_with_parent, initargs=(os.getpid(),)
    ) as pool:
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


def _run_shards_ray(
    card: DatasetCard,
    spec: EnvSpec,
    partial: Path,
    todo: list[int],
    workers: int,
    address: str | None,
    on_done: Callable[[ShardResult], None],
) -> None:
    # The session's, as for `score`: a local Ray started here dies with this process, however it dies.
    with ray_session(workers, address) as ray:
        remote = ray.remote(_build_shard_bytes)
        pending = [remote.remote(card, spec, s) for s in todo]
        try:
            with task_errors(ray, "building shards", "run the same command again (finished shards are kept)."):
                while pending:
                    done, pending = ray.wait(pending, num_returns=1)
                    result, data = ray.get(done[0])
                    atomic_write_bytes(_shard_path(partial, result.shard), data)
                    on_done(result)
        except BaseException:
            cancel(ray, pending)
            raise


def collect(
    card: DatasetCard,
    workers: int = 1,
    overwrite: bool = False,
    executor: str = "process",
    address: str | None = None,
    update_card: bool = False,
    progress: bool | None = None,
    wait: bool = False,
) -> CollectResult:
    """Build `card`'s dataset under $MINARI_DATASETS_PATH; see the module docstring for how.

    workers: parallel shard builders; the bytes do not depend on it.
    overwrite: replace an existing dataset of the same id (else DatasetExistsError).
    executor: "process" (local processes) or "ray" (`address` of a Ray cluster, local if None).
    update_card: write the build's checksum and size into the card's [canonical] table.
    progress: a tqdm bar (steps/s, ETA); None shows it only on a terminal.
    wait: if another process is building this id, wait for it (else DatasetBusyError at once).
    """
    if workers < 1:
        raise InvalidDataArgument(f"workers={workers} must be >= 1.")
    if executor not in EXECUTORS:
        raise InvalidDataArgument(f"executor={executor!r} is not one of {EXECUTORS}.")
    if executor == "ray":
        import_ray()  # a missing Ray or a wrong address fails before any work
        if address:
            check_reachable(address)
    spec = collection_spec(card)
    _check_env_and_expert(card)
    try:
        target = dataset_dir(card.dataset_id)
        _refuse_existing(card, target, overwrite)
        with dataset_lock(target, card.dataset_id, wait=wait):
            _refuse_existing(card, target, overwrite)  # built by the holder we waited for
            return _collect_locked(card, spec, target, workers, overwrite, executor, address, update_card, progress)
    except OSError as e:
        if isinstance(e, PomdpBenchError):
            raise
        if e.errno in (errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOTDIR, errno.EEXIST):
            raise DatasetWriteError(
                f"cannot write dataset {card.dataset_id} under {datasets_root_hint()}: {e.strerror} ({e.filename or e}); "
                "free space or fix the permissions of $MINARI_DATASETS_PATH, then run the same command again "
                "(finished shards are kept)."
            ) from None
        raise


def _refuse_existing(card: DatasetCard, target: Path, overwrite: bool) -> None:
    if target.exists() and not overwrite:
        raise DatasetExistsError(
            f"dataset {card.dataset_id} already exists at {target}; pass --overwrite (overwrite=True) to rebuild it, "
            f"or check it with `pomdp-bench datasets verify {card.name}`."
        )


def _collect_locked(
    card: DatasetCard,
    spec: EnvSpec,
    target: Path,
    workers: int,
    overwrite: bool,
    executor: str,
    address: str | None,
    update_card: bool,
    progress: bool | None,
) -> CollectResult:
    start = time.perf_counter()
    partial = _partial_dir(card.dataset_id)
    fingerprint = _fingerprint(card, spec)
    build_json = partial / "build.json"
    if partial.exists() and _read_json(build_json) != fingerprint:
        shutil.rmtree(partial)  # left by a build of another card version (or damaged): its shards are not ours
    (partial / "shards").mkdir(parents=True, exist_ok=True)
    for stale in (partial / "shards").glob("*.tmp"):  # half-written by a killed build; we hold the lock
        stale.unlink()
    if not build_json.exists():
        atomic_write_text(build_json, json.dumps(fingerprint))

    todo = [s for s in range(card.num_shards) if not _shard_path(partial, s).exists()]
    reused = card.num_shards - len(todo)
    show = sys.stderr.isatty() if progress is None else progress
    from tqdm import tqdm

    total_steps = card.num_episodes * card.episode_length
    # ncols: a terminal that reports 0 columns (a pty without a size) would get an empty bar.
    bar = tqdm(
        total=total_steps,
        unit="step",
        unit_scale=True,
        desc=card.name,
        disable=not show,
        ncols=min(shutil.get_terminal_size((100, 20)).columns, 120),
    )
    bar.update(sum(len(card.shard_range(s)) for s in range(card.num_shards) if s not in todo) * card.episode_length)
    try:
        _run_shards(
            card,
            spec,
            partial,
            todo,
            workers,
            executor,
            address,
            lambda r: bar.update(len(card.shard_range(r.shard)) * card.episode_length),
        )
    finally:
        bar.close()

    result = _assemble(card, spec, partial, target, overwrite)
    seconds = time.perf_counter() - start
    sha256, size_bytes, num_episodes, num_steps = result
    matches = None if not card.sha256 else (card.sha256 == sha256 and card.size_bytes == size_bytes)
    if update_card:
        update_card_checksum(card, sha256, size_bytes)
    return CollectResult(
        card.dataset_id,
        target,
        num_episodes,
        num_steps,
        sha256,
        size_bytes,
        seconds,
        len(todo),
        reused,
        matches,
        update_card,
    )


def _read_json(path: Path) -> object:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _shard_summary(card: DatasetCard, path: Path) -> tuple[ShardStats, int, int]:
    """(stats, steps, episodes) of a finished shard; a damaged one is deleted so the next run rebuilds it."""
    try:
        with open_h5(path, "r") as f:
            stats = ShardStats.from_json(json.loads(f.attrs["stats"]))
            steps = int(sum(int(f[g].attrs["total_steps"]) for g in f))
            episodes = len(f)
    except Exception as e:  # noqa: BLE001 — whatever h5py raises on a damaged file, the shard is unusable
        path.unlink(missing_ok=True)
        raise DatasetVerificationError(
            f"shard {path} of {card.dataset_id} is damaged ({type(e).__name__}: {e}); "
            "it was deleted: run the same command again to rebuild it."
        ) from None
    return stats, steps, episodes


def _assemble(
    card: DatasetCard, spec: EnvSpec, partial: Path, target: Path, overwrite: bool
) -> tuple[str, int, int, int]:
    shard_files = [_shard_path(partial, s) for s in range(card.num_shards)]
    stats = None
    num_steps = 0
    for shard, path in enumerate(shard_files):
        s, steps, episodes = _shard_summary(card, path)
        if episodes != len(card.shard_range(shard)):
            path.unlink()
            raise DatasetVerificationError(
                f"shard {path} holds {episodes} episodes, the card's shard {shard} has "
                f"{len(card.shard_range(shard))}; it was deleted: run the command again."
            )
        num_steps += steps
        stats = s if stats is None else stats.merge(s)
    assembled = partial / "dataset"
    if assembled.exists():
        shutil.rmtree(assembled)
    data_dir = assembled / "data"
    data_dir.mkdir(parents=True)
    main = data_dir / MAIN_FILE
    with atomic_path(main) as tmp_main:
        num_episodes = merge_shards(shard_files, tmp_main)
    # The merged file must hold exactly the card's episodes before anything is published or advised.
    with open_h5(main, "r") as f:
        merged_steps = int(sum(int(f[g].attrs["total_steps"]) for g in f))
        merged_episodes = len(f)
    if not merged_episodes == num_episodes == card.num_episodes or merged_steps != num_steps:
        raise DatasetVerificationError(
            f"the merged {main} holds {merged_episodes} episodes / {merged_steps} steps, expected {card.num_episodes} / "
            f"{num_steps}; nothing was published. Delete {partial} and run the command again."
        )
    sha256, size_bytes = file_sha256(main), main.stat().st_size
    env = gym.make(spec, disable_env_checker=True)
    try:
        write_metadata(data_dir, _metadata(card, spec, env, num_episodes, num_steps, sha256, size_bytes, stats))  # type: ignore[arg-type]
    finally:
        env.close()
    _ensure_namespace(card.dataset_id)
    if target.exists() and not overwrite:  # created without the lock (by hand, or by another tool)
        raise DatasetExistsError(
            f"dataset {card.dataset_id} appeared at {target} during the build; pass --overwrite to replace it."
        )
    target.parent.mkdir(parents=True, exist_ok=True)
    old = publish(assembled, target)
    if old is not None and old.exists():
        shutil.rmtree(old)
    shutil.rmtree(partial)
    return sha256, size_bytes, num_episodes, num_steps
