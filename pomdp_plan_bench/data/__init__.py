"""Offline data: dataset cards, collection into Minari datasets, and the window sampler.

import pomdp_plan_bench.data as D
ds = D.load("memorymaze2d-9x9-mini")            # a minari.MinariDataset (built on demand)
arrays = D.load_arrays(ds)                      # every episode, concatenated, in memory
sampler = D.WindowSampler(arrays, context_length=100, plan_horizon=64, seed=0)
batch = sampler.sample(256)                     # a WindowBatch
stats = D.load_stats("memorymaze2d-9x9-mini")   # per-dimension mean/std
seeds = D.episode_seeds(ds)                     # each episode's reset seed (a true replay)
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pomdp_plan_bench.data.api import episode_seeds, load, load_stats
    from pomdp_plan_bench.data.cards import DatasetCard, find_card, list_cards, parse_card
    from pomdp_plan_bench.data.checks import VerifyReport, verify
    from pomdp_plan_bench.data.collector import CollectResult, collect, dataset_dir
    from pomdp_plan_bench.data.sampler import EpisodeArrays, WindowSampler, load_arrays
    from pomdp_plan_bench.data.stats import NormalizationStats
    from pomdp_plan_bench.data.windows import WindowBatch

# Each name is imported on first use: `pomdp_plan_bench.data.windows` (all a sampling model needs)
# must not load h5py and Minari, which `api`, `checks` and `collector` import.
_HOME = {
    "episode_seeds": "api",
    "load": "api",
    "load_stats": "api",
    "DatasetCard": "cards",
    "find_card": "cards",
    "list_cards": "cards",
    "parse_card": "cards",
    "VerifyReport": "checks",
    "verify": "checks",
    "CollectResult": "collector",
    "collect": "collector",
    "dataset_dir": "collector",
    "EpisodeArrays": "sampler",
    "WindowSampler": "sampler",
    "load_arrays": "sampler",
    "NormalizationStats": "stats",
    "WindowBatch": "windows",
}


def __getattr__(name: str) -> object:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'pomdp_plan_bench.data' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"pomdp_plan_bench.data.{home}"), name)
    globals()[name] = value
    return value


__all__ = [
    "CollectResult",
    "DatasetCard",
    "EpisodeArrays",
    "NormalizationStats",
    "VerifyReport",
    "WindowBatch",
    "WindowSampler",
    "collect",
    "dataset_dir",
    "episode_seeds",
    "find_card",
    "list_cards",
    "load",
    "load_arrays",
    "load_stats",
    "parse_card",
    "verify",
]
