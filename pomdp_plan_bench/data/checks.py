"""`pomdp-bench datasets verify`: is a built dataset the one its card describes, whole and well-formed?

Checks, each reported by name; a damaged dataset gives FAIL lines, never an exception:
* files: data/main_data.hdf5 and data/metadata.json exist;
* checksum (metadata): metadata.json (normalization statistics included) matches its own
  `metadata_sha256`; its spaces are the env's and its statistics are whole and finite;
* checksum (build), checksum (card): sha256 and size of data/main_data.hdf5 equal the ones recorded
  at build time (metadata.json) and the card's canonical ones (where the card has them);
* counts: episodes and steps match the card and metadata.json;
* statistics: the normalization statistics in metadata.json equal those recomputed from the data;
* episodes: ids 0..E-1 in order, seed = card.seed + i, T+1 observations for T actions/rewards/flags,
  the episode ends (terminated or truncated) at its last step and only there, T <= episode_length;
* spaces: every observation and action lies in its space (dtype, shape, bounds), vectorized per array;
* splits: no other card of the same env with another split plays the same levels: the same
  split kwarg with intersecting seed ranges, or (where both datasets are built and the card names
  a `layout_key`) a shared level id in info["state"].
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import h5py
import numpy as np

from pomdp_plan_bench.data.cards import DatasetCard, list_cards
from pomdp_plan_bench.data.collector import dataset_dir, make_collection_env
from pomdp_plan_bench.data.episodes import Episode
from pomdp_plan_bench.data.stats import NormalizationStats, ShardStats
from pomdp_plan_bench.data.storage import (
    MAIN_FILE,
    METADATA_FILE,
    metadata_checksum_problem,
    read_metadata,
    space_json,
)
from pomdp_plan_bench.errors import DatasetCardError, DatasetVerificationError, DataSourceError
from pomdp_plan_bench.fileio import file_sha256


@dataclass
class Check:
    name: str
    ok: bool
    detail: str


@dataclass
class VerifyReport:
    dataset_id: str
    checks: list[Check] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    def add(self, name: str, ok: bool, detail: str) -> None:
        self.checks.append(Check(name, bool(ok), detail))

    def raise_if_failed(self) -> None:
        """Raise DatasetVerificationError naming every failed check."""
        failed = [f"{c.name}: {c.detail}" for c in self.checks if not c.ok]
        if failed:
            raise DatasetVerificationError(
                f"dataset {self.dataset_id} fails verification: "
                + " | ".join(failed)
                + "; rebuild it with `pomdp-bench collect --overwrite`."
            )


def _in_space(x: np.ndarray, space: gym.Space) -> str | None:
    """None if every row of `x` (N, ...) lies in `space`, else why not."""
    if isinstance(space, gym.spaces.Discrete):
        if not np.issubdtype(x.dtype, np.integer) or x.ndim != 1:
            return f"dtype {x.dtype} shape {x.shape}, expected 1-d integers"
        bad = (x < space.start) | (x >= space.start + space.n)
        return f"{int(bad.sum())} values outside [{space.start}, {space.start + space.n})" if bad.any() else None
    if isinstance(space, gym.spaces.Box):
        if x.shape[1:] != space.shape or x.dtype != space.dtype:
            return f"dtype {x.dtype} shape {x.shape[1:]}, expected {space.dtype} {space.shape}"
        bad = ~((x >= space.low) & (x <= space.high))
        if np.issubdtype(x.dtype, np.floating):
            bad |= ~np.isfinite(x)
        return f"{int(bad.sum())} entries outside the bounds" if bad.any() else None
    return None  # other spaces: not checked element-wise


def _check_tree(
    node: h5py.Group | h5py.Dataset, space: gym.Space, rows: int, where: str, read: dict | None = None, key: str = ""
) -> list[str]:
    """Problems of `node` against `space`; the arrays read are kept in `read` (by key path) for the statistics."""
    if isinstance(space, gym.spaces.Dict):
        if not isinstance(node, h5py.Group) or set(node) != set(space.spaces):
            return [f"{where}: keys {sorted(node) if isinstance(node, h5py.Group) else '-'} != {sorted(space.spaces)}"]
        return [
            e
            for k in space.spaces
            for e in _check_tree(node[k], space.spaces[k], rows, f"{where}/{k}", read, f"{key}/{k}")
        ]
    x = node[()]
    if read is not None:
        read[key] = x
    errors = []
    if len(x) != rows:
        errors.append(f"{where}: {len(x)} rows, expected {rows}")
    why = _in_space(np.asarray(x), space)
    if why:
        errors.append(f"{where}: {why}")
    return errors


def _why(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"


def _guarded(report: VerifyReport, name: str, check: Callable[[], tuple[bool, str]]) -> bool:
    """Run one check; whatever a damaged file makes it raise becomes its FAIL line."""
    try:
        ok, detail = check()
    except Exception as e:  # noqa: BLE001 — h5py/json raise many types on damaged bytes; each is a failure to report
        ok, detail = False, f"could not be checked: {_why(e)}"
    report.add(name, ok, detail)
    return ok


def _level_ids(card: DatasetCard) -> set[str] | None:
    """Fingerprints of the levels a built dataset plays: sha1 of the `layout_key` state keys at step 0."""
    path = dataset_dir(card.dataset_id) / "data" / MAIN_FILE
    if not card.layout_key or not path.exists():
        return None
    keys = [k.strip() for k in card.layout_key.split(",")]
    levels = set()
    with h5py.File(path, "r") as f:
        for g in f:
            state = f[g]["infos"]["state"]
            levels.add(hashlib.sha1(b"".join(np.ascontiguousarray(state[k][0]).tobytes() for k in keys)).hexdigest())
    return levels


def _check_metadata(card: DatasetCard, data: Path, env: gym.Env) -> tuple[bool, str]:
    problem = metadata_checksum_problem(data)
    if problem:
        return False, f"{METADATA_FILE}: {problem}"
    meta = read_metadata(data)
    problems = []
    for key, space in (("observation_space", env.observation_space), ("action_space", env.action_space)):
        if meta.get(key) != space_json(space):
            problems.append(f"{key} differs from the env's")
    ours = meta.get("pomdp_plan_bench", {})
    stats = NormalizationStats.from_summary(ours["normalization"])
    count = ours["normalization"]["observations"]["count"]
    if count != meta["total_steps"] + meta["total_episodes"]:
        problems.append(
            f"statistics count {count} observations, the data {meta['total_steps'] + meta['total_episodes']}"
        )
    arrays = [
        a
        for a in (
            stats.obs_mean,
            stats.obs_std,
            stats.obs_min,
            stats.obs_max,
            stats.action_mean,
            stats.action_std,
            stats.action_frequency,
        )
        if a is not None
    ]
    if not all(np.isfinite(a).all() for a in arrays) or (stats.obs_std < 0).any():
        problems.append("normalization statistics are not finite (or a std is negative)")
    if problems:
        return False, "; ".join(problems)
    return True, f"{METADATA_FILE} matches its metadata_sha256; spaces and statistics consistent"


def _digest(main: Path, memo: dict) -> tuple[str, int]:
    """sha256 and size of `main`, hashed once per verify (`memo` lives for one call)."""
    if "sha256" not in memo:
        memo["sha256"], memo["size"] = file_sha256(main), main.stat().st_size
    return memo["sha256"], memo["size"]


def _build_checksum_check(main: Path, meta: dict | None, memo: dict) -> tuple[bool, str]:
    digest, size = _digest(main, memo)
    if meta is None:
        return False, f"sha256 {digest} / {size} bytes, and no readable {METADATA_FILE} recording the build's"
    checksum = meta.get("pomdp_plan_bench", {}).get("checksum", {})
    recorded, recorded_size = checksum.get("sha256", "-"), checksum.get("size_bytes", "-")
    return (
        digest == recorded and size == recorded_size,
        f"sha256 {digest} / {size} bytes vs recorded at build {recorded} / {recorded_size} bytes",
    )


def _card_checksum_check(card: DatasetCard, main: Path, memo: dict) -> tuple[bool, str]:
    digest, size = _digest(main, memo)
    return (
        digest == card.sha256 and size == card.size_bytes,
        f"sha256 {digest} / {size} bytes vs card {card.sha256} / {card.size_bytes} bytes",
    )


def _scan_episodes(card: DatasetCard, main: Path, env: gym.Env) -> tuple[list[str], int, list[str], ShardStats | None]:
    """(episode group names, total steps, problems, statistics recomputed as the build merges them) of the main file."""
    obs_space, act_space = env.observation_space, env.action_space
    errors: list[str] = []
    total_steps = 0
    stats: ShardStats | None = None
    shard: ShardStats | None = None
    with h5py.File(main, "r") as f:
        names = list(f)
        expected = [f"episode_{i}" for i in range(len(names))]
        if sorted(names) != sorted(expected):
            errors.append(f"episode groups {names[:3]}... are not episode_0..episode_{len(names) - 1}")
        for i in range(len(names)):
            where = f"episode_{i}"
            try:
                g = f[where]
                T = int(g["rewards"].shape[0])
                total_steps += T
                attrs = (int(g.attrs["id"]), int(g.attrs["seed"]), int(g.attrs["total_steps"]))
                if attrs != (i, card.episode_seed(i), T):
                    errors.append(
                        f"{where}: attrs id, seed, total_steps = {attrs}, expected {(i, card.episode_seed(i), T)}"
                    )
                if not 1 <= T <= card.episode_length:
                    errors.append(f"{where}: {T} steps, expected 1..{card.episode_length}")
                ends = g["terminations"][()] | g["truncations"][()]
                if len(ends) != T or not ends[-1] or ends[:-1].any():
                    errors.append(
                        f"{where}: the episode must end (terminated or truncated) at its last step and only there"
                    )
                obs: dict = {}
                errors += _check_tree(g["observations"], obs_space, T + 1, f"{where}/observations", obs)
                acts: dict = {}
                errors += _check_tree(g["actions"], act_space, T, f"{where}/actions", acts)
                if "infos" in g:
                    for key, ds in g["infos"]["state"].items():
                        if len(ds) != T + 1:
                            errors.append(f"{where}/infos/state/{key}: {len(ds)} rows, expected {T + 1}")
                if not errors:
                    # Merged per episode within a shard, then shard by shard: the build's order, so the sums agree.
                    observations = (
                        {k[1:]: v for k, v in obs.items()} if isinstance(obs_space, gym.spaces.Dict) else obs[""]
                    )
                    episode = Episode(i, observations, acts[""], np.zeros(0), np.zeros(0, bool), np.zeros(0, bool), {})
                    e_stats = ShardStats.of_episodes([episode], obs_space, act_space)
                    shard = e_stats if i % card.shard_size == 0 or shard is None else shard.merge(e_stats)
                    if (i + 1) % card.shard_size == 0 or i == len(names) - 1:
                        stats = shard if stats is None else stats.merge(shard)
            except Exception as e:  # noqa: BLE001 — a damaged episode must not hide the others
                errors.append(f"{where}: unreadable ({_why(e)})")
    return names, total_steps, errors, None if errors else stats


def _same_numbers(a: object, b: object) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same_numbers(a[k], b[k]) for k in a)
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    try:
        x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return x.shape == y.shape and bool(np.allclose(x, y, rtol=1e-9, atol=1e-12))


def _stats_check(meta: dict | None, scan: list) -> tuple[bool, str]:
    if not scan or scan[2] is None:
        return False, "not recomputed: the episodes could not all be read"
    stored = (meta or {}).get("pomdp_plan_bench", {}).get("normalization")
    if stored is None:
        return False, f"{METADATA_FILE} holds no normalization statistics"
    if not _same_numbers(stored, scan[2].summary()):
        return False, f"the normalization statistics in {METADATA_FILE} are not those of the data; rebuild the dataset"
    return True, "normalization statistics equal those recomputed from the data"


def dataset_problem(dataset_id: str, num_episodes: int | None = None) -> str | None:
    """A quick check (no hashing of the data) of a built dataset: None if whole, else what is broken.

    Files present, metadata.json readable and matching its own checksum, the data file's size as
    recorded, and episode groups episode_0..E-1 with E the metadata's (and `num_episodes`, if given).
    """
    data = dataset_dir(dataset_id) / "data"
    main = data / MAIN_FILE
    for path in (main, data / METADATA_FILE):
        if not path.is_file():
            return f"{path} is missing"
    try:
        meta = read_metadata(data)
        episodes = meta["total_episodes"]
        if "pomdp_plan_bench" in meta:  # else a Minari dataset written by another tool: only Minari's fields to check
            problem = metadata_checksum_problem(data)
            if problem:
                return f"{data / METADATA_FILE}: {problem}"
            recorded_size = meta["pomdp_plan_bench"]["checksum"]["size_bytes"]
            if main.stat().st_size != recorded_size:
                return f"{main} has {main.stat().st_size} bytes, {recorded_size} recorded at build"
        if num_episodes is not None and episodes != num_episodes:
            return f"metadata.json says {episodes} episodes, the card {num_episodes}"
        with h5py.File(main, "r") as f:
            names = set(f)
        if names != {f"episode_{i}" for i in range(episodes)}:
            return f"{main} holds {len(names)} episode groups, not episode_0..episode_{episodes - 1}"
    except Exception as e:  # noqa: BLE001 — any failure to read is the answer: the dataset is broken
        return f"{data} cannot be read ({_why(e)})"
    return None


def dataset_status(card: DatasetCard) -> str:
    """'-' (not built), 'building' (a build holds its lock), 'broken (why)' or 'built'."""
    from pomdp_plan_bench.data.lock import is_locked

    root = dataset_dir(card.dataset_id)
    if not root.exists():
        return "building" if is_locked(root) else "-"
    problem = dataset_problem(card.dataset_id, card.num_episodes)
    return f"broken ({problem})" if problem else "built"


def verify(card: DatasetCard, cards: list[DatasetCard] | None = None) -> VerifyReport:
    """Run every check on `card`'s built dataset; `cards` are the other cards for the split check."""
    report = VerifyReport(card.dataset_id)
    root = dataset_dir(card.dataset_id)
    data = root / "data"
    main, meta_path = data / MAIN_FILE, data / METADATA_FILE
    if not root.exists():
        raise DataSourceError(
            f"dataset {card.dataset_id} is not built (no {root}); run `pomdp-bench collect {card.name}`."
        )
    missing = [str(p) for p in (main, meta_path) if not p.is_file()]
    report.add(
        "files",
        not missing,
        f"missing: {', '.join(missing)}" if missing else f"{MAIN_FILE} and {METADATA_FILE} present",
    )
    meta: dict | None = None
    if meta_path.is_file():
        try:
            meta = read_metadata(data)
        except DataSourceError as e:
            report.add("checksum (metadata)", False, str(e))
    env = make_collection_env(card)
    try:
        if meta is not None:
            _guarded(report, "checksum (metadata)", lambda: _check_metadata(card, data, env))
        if main.is_file():
            memo: dict = {}
            _guarded(report, "checksum (build)", lambda: _build_checksum_check(main, meta, memo))
            if card.sha256:
                _guarded(report, "checksum (card)", lambda: _card_checksum_check(card, main, memo))
            else:
                report.add(
                    "checksum (card)", True, "the card has no canonical checksum yet (collect --update-card fills it)"
                )
            scan: list = []
            _guarded(report, "episodes and spaces", lambda: _episodes_check(card, main, env, scan))
            _guarded(report, "counts", lambda: _counts_check(card, meta, scan))
            _guarded(report, "statistics", lambda: _stats_check(meta, scan))
    finally:
        env.close()
    _guarded(report, "splits", lambda: _check_splits(card, cards))
    return report


def _episodes_check(card: DatasetCard, main: Path, env: gym.Env, scan: list) -> tuple[bool, str]:
    names, steps, errors, stats = _scan_episodes(card, main, env)
    scan += [names, steps, stats]
    more = f" (+{len(errors) - 5} more)" if len(errors) > 5 else ""
    return not errors, "; ".join(
        errors[:5]
    ) + more or "boundaries consistent; every observation and action in its space"


def _counts_check(card: DatasetCard, meta: dict | None, scan: list) -> tuple[bool, str]:
    if not scan:
        return False, f"the episodes of {MAIN_FILE} could not be counted"
    names, steps, _ = scan
    m_eps = (meta or {}).get("total_episodes", "-")
    m_steps = (meta or {}).get("total_steps", "-")
    ok = len(names) == card.num_episodes == m_eps and steps == m_steps
    return ok, (
        f"{len(names)} episodes / {steps} steps in the file, {m_eps} / {m_steps} in metadata.json, "
        f"{card.num_episodes} episodes in the card"
    )


def _check_splits(card: DatasetCard, cards: list[DatasetCard] | None) -> tuple[bool, str]:
    if cards is None:
        try:
            cards = list_cards(card.path.parent)
        except DatasetCardError as e:  # a broken sibling card must fail this check, never switch it off
            return False, f"cannot compare with the other cards: {e}"
    others = [c for c in cards if c.env_id == card.env_id and c.split != card.split]
    problems, notes = [], []
    mine = set(range(card.seed, card.seed + card.num_episodes))
    try:
        my_levels = _level_ids(card)
    except Exception as e:  # noqa: BLE001 — a damaged file is reported by the other checks; say why here too
        return False, f"cannot read this dataset's levels ({_why(e)})"
    for other in others:
        same_kwarg = card.env_kwargs.get("split") == other.env_kwargs.get("split")
        shared = mine & set(range(other.seed, other.seed + other.num_episodes))
        if same_kwarg and shared:
            problems.append(f"{other.name} ({other.split}) plays the same split kwarg with {len(shared)} shared seeds")
        try:
            levels = _level_ids(other) if other.layout_key == card.layout_key else None
        except Exception as e:  # noqa: BLE001 — another dataset's damage blocks the level comparison
            problems.append(
                f"cannot read the levels of {other.name} ({_why(e)}); run `pomdp-bench datasets verify {other.name}`"
            )
            continue
        if my_levels is not None and levels is not None:
            common = my_levels & levels
            if common:
                problems.append(f"{other.name} shares {len(common)} levels (same {card.layout_key} at step 0)")
            notes.append(f"{other.name}: levels disjoint ({len(my_levels)} vs {len(levels)} distinct)")
        else:
            notes.append(f"{other.name}: card seeds/splits disjoint")
    return not problems, "; ".join(problems) if problems else (
        "; ".join(notes) or "no other split of this env has a card"
    )
