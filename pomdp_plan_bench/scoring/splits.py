"""The check, at score time, that no training dataset was collected on the split scoring uses."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import gymnasium
from gymnasium.envs.registration import parse_env_id

from pomdp_plan_bench.errors import EnvVersionMismatch, SplitLeak

SCORE_SPLIT = "test"


@dataclass(frozen=True)
class CardSplit:
    """The three fields of a dataset card the check needs."""

    path: Path
    dataset_id: str
    env_id: str
    role: str  # the card's `split`: what the dataset is for ("train", "validation", "test")
    collected_on: str | None  # env_kwargs["split"]: the env split its episodes came from


def read_card_splits(directory: Path) -> list[CardSplit]:
    """The split fields of every *.toml card in `directory` (none if the folder does not exist).

    Read directly from the TOML so that one card the datasets module would reject for an unrelated
    field does not stop scoring; a card that is not TOML (or not UTF-8) at all is a DatasetCardError
    naming it, never skipped: a skipped card could be the one that collected on the test split.
    """
    from pomdp_plan_bench.data.cards import read_card_toml

    if not directory.is_dir():
        return []
    out = []
    for path in sorted(directory.glob("*.toml")):
        raw = read_card_toml(path)
        kwargs = raw.get("env_kwargs", {}) if isinstance(raw.get("env_kwargs", {}), dict) else {}
        out.append(
            CardSplit(
                path=path,
                dataset_id=str(raw.get("dataset_id", path.stem)),
                env_id=str(raw.get("env_id", "")),
                role=str(raw.get("split", "")),
                collected_on=kwargs.get("split"),
            )
        )
    return out


def _same_env(a: str, b: str) -> bool:
    try:
        return gymnasium.spec(a).id == gymnasium.spec(b).id
    except gymnasium.error.Error:
        return a == b


def default_cards_dir() -> Path:
    try:
        from pomdp_plan_bench.data.cards import cards_dir

        return cards_dir()
    except ImportError:  # the datasets module is optional for scoring
        from pomdp_plan_bench.resources import shipped

        return shipped("datasets")


def check_test_split_unused(env_id: str, dataset_id: str | None = None, directory: str | Path | None = None) -> None:
    """Raise SplitLeak if a training/validation card of `env_id` (or the card `dataset_id`) was
    collected on the test split. No cards folder, or no cards, passes."""
    cards = read_card_splits(Path(directory) if directory is not None else default_cards_dir())
    for card in cards:
        named = dataset_id is not None and dataset_id in (card.dataset_id, card.path.stem)
        if not (named or _same_env(card.env_id, env_id)):
            continue
        if named and card.role == SCORE_SPLIT:
            raise SplitLeak(
                f"--dataset-id {dataset_id!r} names the test dataset {card.path}; a model scored on the "
                f"test split must be trained on a 'train' dataset."
            )
        if card.collected_on == SCORE_SPLIT and (card.role != SCORE_SPLIT or named):
            raise SplitLeak(
                f"dataset card {card.path} ({card.dataset_id}, role {card.role!r}) collects {card.env_id} on "
                f"env_kwargs split={SCORE_SPLIT!r}, the split `pomdp-bench score` evaluates on; collect training "
                f"data with split='train' so test maps stay unseen."
            )


def check_same_version(env_id: str, other_id: str, what: str) -> None:
    """Raise EnvVersionMismatch if `other_id` is another version of the env `env_id` (Gymnasium's
    rule: a new version may change results, so the two must not be mixed)."""
    ns, name, version = parse_env_id(env_id.split(":")[-1])
    other_ns, other_name, other_version = parse_env_id(other_id.split(":")[-1])
    if (ns, name) == (other_ns, other_name) and version != other_version:
        raise EnvVersionMismatch(
            f"{what} was made with {other_id}, but this is {env_id}: results of two env versions are not "
            f"comparable. Rebuild it with {env_id} (a dataset: `pomdp-bench collect`; a result: `pomdp-bench score`)."
        )


def check_dataset_version(env_id: str, dataset_id: str | None, directory: str | Path | None = None) -> None:
    """The dataset card named by `dataset_id` (if found) must be for the same version of `env_id`."""
    if dataset_id is None:
        return
    for card in read_card_splits(Path(directory) if directory is not None else default_cards_dir()):
        if dataset_id in (card.dataset_id, card.path.stem):
            check_same_version(env_id, card.env_id, f"dataset {dataset_id!r} ({card.path})")
