"""The offline-data API: load a dataset by id (building a `-mini` card on demand), its statistics, its episodes' seeds."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from pomdp_plan_bench.data.cards import DatasetCard, find_card
from pomdp_plan_bench.data.collector import collect, dataset_dir
from pomdp_plan_bench.data.stats import NormalizationStats
from pomdp_plan_bench.data.storage import read_metadata
from pomdp_plan_bench.errors import DatasetCardError, DatasetExistsError, DataSourceError, InvalidDataArgument


def _card_or_none(name_or_id: str) -> DatasetCard | None:
    try:
        return find_card(name_or_id)
    except DatasetCardError:
        return None


def _damaged(dataset_id: str, problem: str, card: DatasetCard | None) -> DataSourceError:
    name = card.name if card is not None else dataset_id
    return DataSourceError(
        f"dataset {dataset_id} is damaged: {problem}; see `pomdp-bench datasets verify {name}` and "
        f"rebuild it with `pomdp-bench collect {name} --overwrite`."
    )


def _build_hint(card: DatasetCard | None) -> str:
    """How to build a dataset that is not here (they are built from their cards, not downloaded)."""
    if card is None:
        return "see `pomdp-bench datasets list` for the cards, then build one with `pomdp-bench collect NAME`"
    return (
        f"build it with `pomdp-bench collect {card.name}` (these datasets are built from their cards, not "
        "downloaded: minari.load_dataset's download=True cannot fetch them)"
    )


def load(name_or_id: str, build_mini: bool = True, verify: bool = False) -> Any:
    """The `minari.MinariDataset` of a card name or dataset id; use it rather than `minari.load_dataset`,
    whose not-found message suggests a download these locally built datasets do not have.

    A dataset that is not built yet is collected first if its card is a `-mini` card and
    `build_mini` is True (seconds); a full dataset must be collected explicitly (`pomdp-bench collect`).
    A damaged dataset (files missing, metadata that fails its checksum, fewer episodes than recorded)
    raises DataSourceError; it is never returned in part.
    verify: run `pomdp_plan_bench.data.verify` first and raise DatasetVerificationError on a failure.
    """
    import minari

    from pomdp_plan_bench.data.checks import dataset_problem

    card = _card_or_none(name_or_id)
    dataset_id = card.dataset_id if card is not None else name_or_id
    if not dataset_dir(dataset_id).exists():
        if card is not None and card.is_mini and build_mini:
            try:
                collect(card, progress=False, wait=True)  # another process building it: wait for that build
            except DatasetExistsError:
                pass  # the build we waited for published it
        else:
            raise DataSourceError(
                f"dataset {dataset_id} is not built under {dataset_dir(dataset_id).parent}; {_build_hint(card)}."
            )
    if verify:
        if card is None:
            raise DataSourceError(f"verify=True needs the card of {dataset_id}; see `pomdp-bench datasets list`.")
        from pomdp_plan_bench.data.checks import verify as run_checks

        run_checks(card).raise_if_failed()
    problem = dataset_problem(dataset_id, card.num_episodes if card is not None else None)
    if problem:
        raise _damaged(dataset_id, problem, card)
    try:
        return minari.load_dataset(dataset_id)  # never download=True: these datasets are built here, not hosted
    except FileNotFoundError as e:  # removed since the check above; Minari's own message says download=True
        raise DataSourceError(f"dataset {dataset_id} is not built here ({e}); {_build_hint(card)}.") from None
    except Exception as e:  # noqa: BLE001 — Minari's reader fails in many ways on damaged files
        raise _damaged(dataset_id, f"Minari cannot read it ({type(e).__name__}: {e})", card) from None


def load_stats(name_or_id: str) -> NormalizationStats:
    """The normalization statistics stored with a built dataset (refused if metadata.json fails its checksum)."""
    from pomdp_plan_bench.data.storage import metadata_checksum_problem

    card = _card_or_none(name_or_id)
    dataset_id = card.dataset_id if card is not None else name_or_id
    data = dataset_dir(dataset_id) / "data"
    if not dataset_dir(dataset_id).exists():
        raise DataSourceError(f"dataset {dataset_id} is not built; run `pomdp-bench collect` for its card first.")
    meta = read_metadata(data)
    problem = metadata_checksum_problem(data)
    if problem:
        raise _damaged(dataset_id, f"metadata.json: {problem}", card)
    try:
        return NormalizationStats.from_summary(meta["pomdp_plan_bench"]["normalization"])
    except (KeyError, TypeError, ValueError) as e:
        raise DataSourceError(
            f"dataset {dataset_id} has no readable normalization statistics in its metadata.json "
            f"({type(e).__name__}: {e}); it was not built by `pomdp-bench collect`; rebuild it."
        ) from None


def episode_seeds(dataset: Any, episodes: Iterable[int] | None = None) -> list[int]:
    """The reset seed of each episode of a `minari.MinariDataset` (all of them, or those of `episodes`).

    With it an episode replays exactly: ``env = dataset.recover_environment()``, then
    ``env.reset(seed=episode_seeds(dataset, [i])[0])`` and the episode's actions give back its
    observations. For a dataset built from a card, episode i's seed is ``card.episode_seed(i)``.
    """
    total = dataset.total_episodes
    indices = list(range(total)) if episodes is None else list(episodes)
    bad = [i for i in indices if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < total]
    if bad:
        raise InvalidDataArgument(
            f"episode_seeds: episodes {bad[:5]!r} are not episode indices of {dataset.spec.dataset_id}, "
            f"which holds episodes 0..{total - 1}; pass ints in that range (None takes them all)."
        )
    seeds = [m.get("seed") for m in dataset.storage.get_episode_metadata([int(i) for i in indices])]
    missing = [i for i, seed in zip(indices, seeds) if seed is None]
    if missing:
        raise DataSourceError(
            f"episode_seeds: {dataset.spec.dataset_id} records no reset seed for episodes {missing[:5]!r}; "
            "it was not built by `pomdp-bench collect` (which records every episode's seed)."
        )
    return [int(seed) for seed in seeds]
