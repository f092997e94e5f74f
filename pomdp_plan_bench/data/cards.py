"""Dataset cards: one small TOML file per dataset under `datasets/`, parsed into a `DatasetCard`.

A card says everything a build needs (env id and kwargs, split, number of episodes, episode
length, expert, seed) and what the canonical build produced (checksum and size of the data file),
so that `pomdp-bench collect ID` rebuilds the same bytes anywhere and `pomdp-bench datasets verify`
can tell a corrupted or different dataset from the canonical one.

Card fields (top level; `[env_kwargs]`, `[eval_env_kwargs]` and `[canonical]` are tables)::

    dataset_id      Minari id, "(namespace/)name-vN", e.g. "pomdp-plan-bench/memorymaze2d-9x9/expert-v0"
    env_id          a registered gymnasium id, e.g. "MemoryMaze2D-9x9-v2"
    split           "train" | "validation" | "test": the role of the dataset
    num_episodes    episodes to collect; episode i is reset with seed `seed + i`
    episode_length  steps per episode (the episode ends earlier if the env ends it)
    expert          "default" (the env's `expert_entry_point`) or "module:Class"
    seed            first episode seed
    format_version  version of this package's on-disk layout (FORMAT_VERSION)
    env_version     the env's version (the N of "-vN" in env_id); a card for another version is refused
    shard_size      episodes per shard (the unit of parallelism and of resuming); default 16
    compression     "gzip" (default), "lzf" or "none"
    description     free text, copied into the Minari metadata
    author, author_email, code_permalink, algorithm_name   Minari metadata (defaults: this project)
    state_keys      info["state"] keys stored in infos/state (default: all); drop what others determine
    layout_key      comma-separated info["state"] keys identifying the level played (split checks)
    [env_kwargs]    kwargs of the collection env (mode="explore" and expose_state=True are added)
    [eval_env_kwargs]  kwargs of the evaluation env (plan mode, usually split="test")
    [canonical]     sha256 (hex) and size_bytes of data/main_data.hdf5 of the canonical build;
                    empty until `pomdp-bench collect ID --update-card` fills them
"""

from __future__ import annotations

import os
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from pomdp_plan_bench.errors import DatasetCardError
from pomdp_plan_bench.fileio import atomic_write_text, read_toml

FORMAT_VERSION = 1
SPLITS: tuple[str, ...] = ("train", "validation", "test")
COMPRESSIONS: tuple[str, ...] = ("gzip", "lzf", "none")
CARDS_ENV_VAR = "POMDP_BENCH_CARDS"

_REQUIRED: dict[str, type] = {
    "dataset_id": str,
    "env_id": str,
    "split": str,
    "num_episodes": int,
    "episode_length": int,
    "expert": str,
    "seed": int,
    "format_version": int,
    "env_version": int,
}
_OPTIONAL: dict[str, tuple[type, Any]] = {
    "shard_size": (int, 16),
    "compression": (str, "gzip"),
    "description": (str, ""),
    "author": (str, "pomdp-plan-bench"),
    "author_email": (str, "pomdp-plan-bench@users.noreply.github.com"),
    "code_permalink": (str, "https://github.com/pomdp-plan-bench/pomdp-plan-bench/tree/main/pomdp_plan_bench/data"),
    "algorithm_name": (str, ""),
    "layout_key": (str, ""),
    "state_keys": (list, []),
}
_TABLES = ("env_kwargs", "eval_env_kwargs", "canonical")
# Bounds on a card's numbers: a card is untrusted input, and collect must not loop for ever on a typo.
MAX_CARD_NUMBERS = {"num_episodes": 10_000_000, "episode_length": 1_000_000, "shard_size": 100_000}
MAX_CARD_STEPS = 10_000_000_000  # num_episodes x episode_length
MAX_SEED = 2**63 - 1
# Minari's own id rule (no dots anywhere), with the version required.
_ID_RE = re.compile(r"^(?:[-_\w][-_\w/]*[-_\w]+/)?[-_\w]+?-v\d+$")


@dataclass(frozen=True)
class DatasetCard:
    """A parsed, validated dataset card."""

    name: str  # the card's file stem, e.g. "memorymaze2d-9x9-mini"
    path: Path
    dataset_id: str
    env_id: str
    split: str
    num_episodes: int
    episode_length: int
    expert: str
    seed: int
    format_version: int
    env_version: int
    shard_size: int = 16
    compression: str = "gzip"
    description: str = ""
    author: str = "pomdp-plan-bench"
    author_email: str = ""
    code_permalink: str = ""
    algorithm_name: str = ""
    state_keys: tuple[str, ...] = ()  # info["state"] keys stored in infos/state; () stores them all
    layout_key: str = ""  # comma-separated info["state"] keys that identify the level (map) played, for split checks
    env_kwargs: dict = field(default_factory=dict)
    eval_env_kwargs: dict = field(default_factory=dict)
    sha256: str = ""
    size_bytes: int = 0

    @property
    def num_shards(self) -> int:
        return -(-self.num_episodes // self.shard_size)

    def shard_range(self, shard: int) -> range:
        """Episode indices of shard `shard`: fixed by the card, never by the number of workers."""
        start = shard * self.shard_size
        return range(start, min(start + self.shard_size, self.num_episodes))

    def episode_seed(self, episode: int) -> int:
        return self.seed + episode

    def subset(self, num_episodes: int) -> DatasetCard:
        """A card for this card's first `num_episodes` episodes, under its own id (previews, benchmarks).

        Its shards are the first shards of this card, so its episodes equal this card's episodes.
        """
        if not 1 <= num_episodes <= self.num_episodes:
            raise DatasetCardError(f"subset({num_episodes}) of {self.name}: expected 1..{self.num_episodes} episodes.")
        base, _, version = self.dataset_id.rpartition("-v")
        return replace(
            self,
            name=f"{self.name}-first{num_episodes}",
            dataset_id=f"{base}-first{num_episodes}-v{version}",
            num_episodes=num_episodes,
            sha256="",
            size_bytes=0,
        )

    @property
    def is_mini(self) -> bool:
        return self.name.endswith("-mini") or "-mini-" in self.name


def cards_dir() -> Path:
    """The folder of dataset cards: $POMDP_BENCH_CARDS, else `datasets/` at the repository root (an
    installed wheel's copy of it)."""
    from pomdp_plan_bench.resources import shipped

    env = os.environ.get(CARDS_ENV_VAR)
    if env:
        return Path(env)
    return shipped("datasets")


def parse_card(path: Path) -> DatasetCard:
    """Read and validate one card file; raise DatasetCardError naming what is wrong."""
    path = Path(path)
    return card_from_dict(read_card_toml(path), path)


def read_card_toml(path: Path) -> dict:
    """The raw TOML table of a card file; DatasetCardError names the file if it cannot be read."""
    return read_toml(
        path,
        DatasetCardError,
        "dataset card",
        missing="see `pomdp-bench datasets list` for the cards",
        alternative="remove it from the cards folder",
    )


def card_from_dict(raw: dict, path: Path) -> DatasetCard:
    """Validate a card's parsed TOML table (see the module docstring for the fields)."""
    where = f"dataset card {path}"
    missing = [k for k in _REQUIRED if k not in raw]
    if missing:
        raise DatasetCardError(
            f"{where} lacks the required field(s) {', '.join(missing)}; add them (see pomdp_plan_bench/data/cards.py for every field)."
        )
    known = set(_REQUIRED) | set(_OPTIONAL) | set(_TABLES)
    unknown = sorted(set(raw) - known)
    if unknown:
        raise DatasetCardError(
            f"{where} has unknown field(s) {', '.join(unknown)}; expected only {', '.join(sorted(known))}."
        )
    values: dict[str, Any] = {}
    for key, kind in _REQUIRED.items():
        values[key] = _typed(where, key, raw[key], kind)
    for key, (kind, default) in _OPTIONAL.items():
        values[key] = _typed(where, key, raw.get(key, default), kind)
    for key in ("env_kwargs", "eval_env_kwargs"):
        table = raw.get(key, {})
        if not isinstance(table, dict):
            raise DatasetCardError(f"{where}: {key} must be a table ([{key}]), got {table!r}.")
        values[key] = dict(table)
    canonical = raw.get("canonical", {})
    if not isinstance(canonical, dict) or set(canonical) - {"sha256", "size_bytes"}:
        raise DatasetCardError(
            f"{where}: [canonical] takes only sha256 (hex string) and size_bytes (int), got {canonical!r}."
        )
    values["sha256"] = _typed(where, "canonical.sha256", canonical.get("sha256", ""), str)
    values["size_bytes"] = _typed(where, "canonical.size_bytes", canonical.get("size_bytes", 0), int)

    if not _ID_RE.match(values["dataset_id"]):
        raise DatasetCardError(
            f"{where}: dataset_id={values['dataset_id']!r} is not a Minari id '(namespace/)name-vN' (letters, digits, '-', '_'; no dots)."
        )
    if values["split"] not in SPLITS:
        raise DatasetCardError(f"{where}: split={values['split']!r} is not one of {SPLITS}.")
    for key in ("num_episodes", "episode_length", "shard_size"):
        if values[key] < 1:
            raise DatasetCardError(f"{where}: {key}={values[key]} must be a positive integer.")
        if values[key] > MAX_CARD_NUMBERS[key]:
            raise DatasetCardError(
                f"{where}: {key}={values[key]} is more than {MAX_CARD_NUMBERS[key]:,}; no dataset of this suite "
                f"needs that many (a typo?). Use a number up to {MAX_CARD_NUMBERS[key]:,}."
            )
    if values["num_episodes"] * values["episode_length"] > MAX_CARD_STEPS:
        raise DatasetCardError(
            f"{where}: num_episodes x episode_length = {values['num_episodes'] * values['episode_length']:,} steps is "
            f"more than {MAX_CARD_STEPS:,}; split it into several datasets or collect fewer steps."
        )
    if not 0 <= values["seed"] <= MAX_SEED - values["num_episodes"]:
        raise DatasetCardError(
            f"{where}: seed={values['seed']} must be in 0..{MAX_SEED - values['num_episodes']} "
            f"(episode i uses seed + i, a 63-bit reset seed)."
        )
    if values["compression"] not in COMPRESSIONS:
        raise DatasetCardError(f"{where}: compression={values['compression']!r} is not one of {COMPRESSIONS}.")
    if values["format_version"] != FORMAT_VERSION:
        raise DatasetCardError(
            f"{where}: format_version={values['format_version']} but this package writes format {FORMAT_VERSION}; update the card or the package."
        )
    if values["sha256"] and not re.fullmatch(r"[0-9a-f]{64}", values["sha256"]):
        raise DatasetCardError(f"{where}: canonical.sha256={values['sha256']!r} is not 64 lowercase hex digits.")
    if not all(isinstance(k, str) for k in values["state_keys"]):
        raise DatasetCardError(
            f"{where}: state_keys={values['state_keys']!r} must be a list of strings (info['state'] keys)."
        )
    values["state_keys"] = tuple(values["state_keys"])
    layout = [k.strip() for k in values["layout_key"].split(",") if k.strip()]
    if values["state_keys"] and not set(layout) <= set(values["state_keys"]):
        raise DatasetCardError(
            f"{where}: layout_key={values['layout_key']!r} names keys missing from state_keys={list(values['state_keys'])}."
        )
    if values["expert"] != "default" and ":" not in values["expert"]:
        raise DatasetCardError(f"{where}: expert={values['expert']!r} must be 'default' or 'module:Class'.")

    import gymnasium

    import pomdp_plan_bench  # noqa: F401  (registers the suite's ids)

    if values["env_id"] not in gymnasium.registry:
        raise DatasetCardError(
            f"{where}: env_id={values['env_id']!r} is not a registered gymnasium id; see `pomdp-bench list` for the ids."
        )
    spec = gymnasium.spec(values["env_id"])
    if spec.version is not None and spec.version != values["env_version"]:
        raise DatasetCardError(
            f"{where}: env_version={values['env_version']} but {values['env_id']} is version {spec.version}; fix env_version."
        )
    for key in ("mode", "expose_state"):
        if key in values["env_kwargs"]:
            raise DatasetCardError(
                f"{where}: env_kwargs sets {key!r}; leave it out (collection always uses mode='explore', expose_state=True)."
            )
    return DatasetCard(name=Path(path).stem, path=Path(path), **values)


def _typed(where: str, key: str, value: Any, kind: type) -> Any:
    # bool is an int in Python; a card saying `seed = true` is a mistake, not seed 1.
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise DatasetCardError(f"{where}: {key}={value!r} must be of type {kind.__name__}.")
    return value


def list_cards(directory: Path | None = None) -> list[DatasetCard]:
    """Every card in the cards folder, sorted by name."""
    directory = cards_dir() if directory is None else Path(directory)
    if not directory.is_dir():
        raise DatasetCardError(
            f"no dataset cards folder at {directory}; set ${CARDS_ENV_VAR} to the folder of *.toml cards."
        )
    return [parse_card(p) for p in sorted(directory.glob("*.toml"))]


def find_card(name_or_id: str, directory: Path | None = None) -> DatasetCard:
    """The card whose file stem or dataset_id is `name_or_id` (a path to a .toml file also works)."""
    if name_or_id.endswith(".toml"):
        return parse_card(Path(name_or_id))
    directory = cards_dir() if directory is None else Path(directory)
    direct = directory / f"{name_or_id}.toml"
    if direct.exists():
        return parse_card(direct)
    cards = list_cards(directory)
    for card in cards:
        if card.dataset_id == name_or_id:
            return card
    names = ", ".join(c.name for c in cards)
    raise DatasetCardError(
        f"no dataset card named or with dataset_id {name_or_id!r} in {directory}; known cards: {names}."
    )


def update_card_checksum(card: DatasetCard, sha256: str, size_bytes: int) -> None:
    """Rewrite the card's [canonical] table in place (temporary file, then rename), keeping its comments."""
    text = card.path.read_text()
    table = f'[canonical]\nsha256 = "{sha256}"\nsize_bytes = {size_bytes}\n'
    pattern = re.compile(r"^\[canonical\]\n(?:(?!\[).*\n?)*", re.MULTILINE)
    if pattern.search(text):
        text = pattern.sub(lambda _: table, text, count=1)
    else:
        text = text.rstrip("\n") + "\n\n" + table
    parse_check = card_from_dict(tomllib.loads(text), card.path)
    assert parse_check.sha256 == sha256
    atomic_write_text(card.path, text)
