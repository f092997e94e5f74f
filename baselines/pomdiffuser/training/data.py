"""What a training run needs from a dataset: its episodes in memory, its layout and its statistics.

The episodes are one flat array (`EpisodeArrays`), read into the process ("memory") or
memory-mapped from a flat copy of them ("mmap"). The copy is written once, outside the dataset's
folder, under $POMDP_BENCH_CACHE (default ~/.cache/pomdp-plan-bench)/arrays/, keyed by the dataset
file's size and mtime, so a rebuilt dataset gets a new one. Ranks of one machine that map the same file
share its pages in the OS page cache instead of holding a copy each.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import h5py
import numpy as np

import pomdp_plan_bench.data as D
from pomdiffuser.layers import ActionSpec
from pomdiffuser.training.config import DataConfig
from pomdiffuser.training.obs_layout import GOAL_KEY, ObsLayout
from pomdp_plan_bench.data.api import load as load_dataset
from pomdp_plan_bench.data.cards import DatasetCard, find_card
from pomdp_plan_bench.data.collector import collect, dataset_dir
from pomdp_plan_bench.data.flat import common_dtype, flatten_observations, obs_keys
from pomdp_plan_bench.errors import (
    DatasetCardError,
    DatasetExistsError,
    DataSourceError,
    InvalidTrainConfig,
)

CACHE_ENV = "POMDP_BENCH_CACHE"
CACHE_VERSION = 1
MIN_STD = 1e-2  # floor of the per-dimension std that normalizes observations, goals and Box actions


@dataclass(frozen=True)
class TrainingData:
    """A dataset ready for the WindowSampler, with what the model and the agent must know about it."""

    card: DatasetCard | None
    dataset_id: str
    env_id: str | None
    arrays: D.EpisodeArrays
    layout: ObsLayout
    action: ActionSpec
    obs_mean: np.ndarray  # (D,) float32
    obs_std: np.ndarray  # (D,) float32

    def goal_stats(self) -> tuple[np.ndarray, np.ndarray]:
        """(G,) mean and std of the goal vector (the statistics of its columns), to normalize it."""
        cols = self.layout.goal_columns
        return self.obs_mean[cols].copy(), np.maximum(self.obs_std[cols], MIN_STD).astype(np.float32)


def resolve_card(cfg: DataConfig) -> DatasetCard | None:
    """The card the config names (its first `episodes` episodes if set), or None for a bare dataset id."""
    try:
        card = find_card(cfg.dataset)
    except DatasetCardError:
        if cfg.episodes:
            raise InvalidTrainConfig(
                f"[data] episodes = {cfg.episodes} needs a dataset card, but {cfg.dataset!r} is not one; "
                "see `pomdp-bench datasets list`."
            ) from None
        return None
    if cfg.episodes and cfg.episodes < card.num_episodes:
        card = card.subset(cfg.episodes)
    return card


def load_training_data(
    cfg: DataConfig, progress: bool = False, mmap: bool = False, build: bool = False
) -> TrainingData:
    """Build the dataset if allowed (a -mini card, or `build`), read or map its arrays, with its stats.

    mmap: memory-map a cached flat copy instead of reading the arrays into memory ([run] arrays).
    build: collect a missing dataset of a card ([run] build).
    """
    card = resolve_card(cfg)
    dataset_id = card.dataset_id if card is not None else cfg.dataset
    if not (dataset_dir(dataset_id) / "data").exists():
        if card is not None and (card.is_mini or build):
            try:
                collect(card, progress=progress, wait=True)  # another run building it: wait for that build
            except DatasetExistsError:
                pass  # the build we waited for published it
        else:
            how = (
                f"set [run] build = true to collect it ({card.num_episodes} episodes), or run `pomdp-bench collect {card.name}`"
                if card is not None
                else "see `pomdp-bench datasets list` for the cards"
            )
            raise DataSourceError(f"dataset {dataset_id} is not built; {how}.")
    ds = load_dataset(dataset_id, build_mini=False)  # refuses a damaged dataset with one clear error
    layout = ObsLayout.of(ds.observation_space, cfg.goal)
    arrays = mapped_arrays(dataset_id) if mmap else D.load_arrays(ds)
    stats = _stats(dataset_id, arrays)
    return TrainingData(
        card=card,
        dataset_id=dataset_id,
        env_id=card.env_id if card is not None else None,
        arrays=arrays,
        layout=layout,
        action=ActionSpec.from_space(ds.action_space),
        obs_mean=stats[0],
        obs_std=stats[1],
    )


def cache_root() -> Path:
    """Where derived copies of datasets go: $POMDP_BENCH_CACHE, else ~/.cache/pomdp-plan-bench."""
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "pomdp-plan-bench")


def mapped_arrays(dataset_id: str) -> D.EpisodeArrays:
    """The dataset's `EpisodeArrays`, memory-mapped read-only from its flat copy (written on first use)."""
    source = dataset_dir(dataset_id) / "data" / "main_data.hdf5"
    if not source.is_file():
        raise DataSourceError(
            f"dataset {dataset_id} is not built (no {source}); run `pomdp-bench collect` for its card."
        )
    st = source.stat()
    folder = cache_root() / "arrays" / dataset_id.replace("/", "__") / f"v{CACHE_VERSION}-{st.st_size}-{st.st_mtime_ns}"
    if not (folder / "meta.json").is_file():
        _write_flat_copy(source, folder)
    meta = json.loads((folder / "meta.json").read_text())
    obs = np.load(folder / "obs.npy", mmap_mode="r")
    actions = np.load(folder / "actions.npy", mmap_mode="r")
    hind_lo, hind_hi = meta["hindsight_columns"]
    goal_columns = np.arange(*meta["goal_columns"]) if meta["goal_columns"] else None
    return D.EpisodeArrays(
        obs=obs,
        actions=actions,
        obs_offsets=np.load(folder / "obs_offsets.npy"),
        act_offsets=np.load(folder / "act_offsets.npy"),
        hindsight=obs[:, hind_lo:hind_hi],  # column views of the map, as `load_arrays` cuts them
        goal_field=obs[:, goal_columns[0] : goal_columns[-1] + 1] if goal_columns is not None else None,
        discrete=meta["discrete"],
        goal_columns=goal_columns,
    )


def _write_flat_copy(source: Path, folder: Path) -> None:
    """Flatten every episode of `source` into .npy files in `folder`, one episode at a time; atomic.

    Several writers (the local rank 0 of several nodes on one shared file system) may race: each
    writes its own temporary folder and the first rename wins.
    """
    from minari.dataset.minari_storage import MinariStorage

    storage = MinariStorage.read(source.parent)
    space, act_space = storage.observation_space, storage.action_space
    keys, dtype = obs_keys(space), common_dtype(space)
    discrete = isinstance(act_space, gym.spaces.Discrete)
    layout = ObsLayout.of(space, "none")
    if GOAL_KEY in layout.keys:
        goal = layout.columns(GOAL_KEY)
        hind = np.concatenate([layout.columns(k) for k in layout.keys if k != GOAL_KEY])
    else:
        goal, hind = None, np.arange(layout.obs_dim)
    if len(hind) == 0 or not np.array_equal(hind, np.arange(hind[0], hind[0] + len(hind))):
        raise DataSourceError(
            f"{source}: the non-goal observation keys are not one column range; use [run] arrays = 'memory'."
        )
    tmp = folder.with_name(f".{folder.name}.{uuid.uuid4().hex}.tmp")
    tmp.mkdir(parents=True)
    try:
        with h5py.File(source, "r") as f:
            n = storage.total_episodes
            groups = [f[f"episode_{i}"] for i in range(n)]
            act_len = np.array([g["actions"].shape[0] for g in groups], dtype=np.int64)
            obs_len = np.array([_rows(g["observations"]) for g in groups], dtype=np.int64)
            act_shape = groups[0]["actions"].shape[1:] if n else ()
            obs_offsets = np.concatenate([[0], np.cumsum(obs_len)]).astype(np.int64)
            act_offsets = np.concatenate([[0], np.cumsum(act_len)]).astype(np.int64)
            obs = np.lib.format.open_memmap(tmp / "obs.npy", "w+", dtype, (int(obs_offsets[-1]), layout.obs_dim))
            actions = np.lib.format.open_memmap(
                tmp / "actions.npy", "w+", np.int64 if discrete else np.float32, (int(act_offsets[-1]), *act_shape)
            )
            for i, g in enumerate(groups):
                o = g["observations"]
                raw = {k: o[k][()] for k in o} if isinstance(o, h5py.Group) else o[()]
                obs[obs_offsets[i] : obs_offsets[i + 1]] = flatten_observations(raw, space, keys, dtype)
                actions[act_offsets[i] : act_offsets[i + 1]] = g["actions"][()]
            obs.flush()
            actions.flush()
            del obs, actions
        np.save(tmp / "obs_offsets.npy", obs_offsets)
        np.save(tmp / "act_offsets.npy", act_offsets)
        meta = {
            "source": str(source),
            "discrete": discrete,
            "hindsight_columns": [int(hind[0]), int(hind[-1]) + 1],
            "goal_columns": [int(goal[0]), int(goal[-1]) + 1] if goal is not None else None,
        }
        (tmp / "meta.json").write_text(json.dumps(meta, indent=2))
        try:
            os.rename(tmp, folder)
        except OSError:
            if not (folder / "meta.json").is_file():  # not a lost race: a real failure
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _rows(node: h5py.Group | h5py.Dataset) -> int:
    """Rows of an episode's observations (a Dict space stores a group of equally long datasets)."""
    if isinstance(node, h5py.Group):
        return _rows(node[next(iter(node))])
    return int(node.shape[0])


def _stats(dataset_id: str, arrays: D.EpisodeArrays) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean/std: the stored statistics, else computed from the arrays."""
    try:
        s = D.load_stats(dataset_id)
        return s.obs_mean.astype(np.float32), s.obs_std.astype(np.float32)
    except DataSourceError:
        x = arrays.obs.astype(np.float64)
        return x.mean(0).astype(np.float32), x.std(0).astype(np.float32)


__all__ = ["GOAL_KEY", "ObsLayout", "TrainingData", "cache_root", "load_training_data", "mapped_arrays", "resolve_card"]
