"""`pomdp-bench datasets verify`: is a built dataset the one its card describes, whole and well-formed?

Checks, each reported by name:
* checksum: sha256 of data/main_data.hdf5 equals the one recorded at build time (metadata.json)
  and the card's canonical one (where the card has it);
* counts: episodes and steps match the card and metadata.json;
* episodes: ids 0..E-1 in order, seed = card.seed + i, T+1 observations for T actions/rewards/flags,
  the episode ends (terminated or truncated) at its last step and only there, T <= episode_length;
* spaces: every observation and action lies in its space (dtype, shape, bounds), vectorized per array;
* splits: no other card of the same env with another split plays the same levels: the same
  split kwarg with intersecting seed ranges, or (where both datasets are built and the card names
  a `layout_key`) a shared level id in info["state"].
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import gymnasium as gym
import h5py
import numpy as np

from pomdp_plan_bench.data.cards import DatasetCard, list_cards
from pomdp_plan_bench.data.collector import dataset_dir
from pomdp_plan_bench.data.storage import MAIN_FILE, file_sha256, read_metadata
from pomdp_plan_bench.errors import DatasetVerificationError, DataSourceError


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
            raise DatasetVerificationError(f"dataset {self.dataset_id} fails verification: " + " | ".join(failed)
                                           + "; rebuild it with `pomdp-bench collect --overwrite`.")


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


def _check_tree(node: h5py.Group | h5py.Dataset, space: gym.Space, rows: int, where: str) -> list[str]:
    if isinstance(space, gym.spaces.Dict):
        if not isinstance(node, h5py.Group) or set(node) != set(space.spaces):
            return [f"{where}: keys {sorted(node) if isinstance(node, h5py.Group) else '-'} != {sorted(space.spaces)}"]
        return [e for k in space.spaces for e in _check_tree(node[k], space.spaces[k], rows, f"{where}/{k}")]
    x = node[()]
    errors = []
    if len(x) != rows:
        errors.append(f"{where}: {len(x)} rows, expected {rows}")
    why = _in_space(np.asarray(x), space)
    if why:
        errors.append(f"{where}: {why}")
    return errors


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


def verify(card: DatasetCard, cards: list[DatasetCard] | None = None) -> VerifyReport:
    """Run every check on `card`'s built dataset; `cards` are the other cards for the split check."""
    from minari.dataset.minari_storage import MinariStorage

    report = VerifyReport(card.dataset_id)
    data = dataset_dir(card.dataset_id) / "data"
    main = data / MAIN_FILE
    if not main.exists():
        raise DataSourceError(f"dataset {card.dataset_id} is not built (no {main}); run `pomdp-bench collect {card.name}`.")
    meta = read_metadata(data)
    ours = meta.get("pomdp_plan_bench", {})
    digest = file_sha256(main)
    recorded = ours.get("checksum", {}).get("sha256", "")
    report.add("checksum (build)", digest == recorded, f"sha256 {digest} vs recorded at build {recorded or '-'}")
    if card.sha256:
        report.add("checksum (card)", digest == card.sha256 and main.stat().st_size == card.size_bytes,
                   f"sha256 {digest} / {main.stat().st_size} bytes vs card {card.sha256} / {card.size_bytes} bytes")
    else:
        report.add("checksum (card)", True, "the card has no canonical checksum yet (collect --update-card fills it)")

    storage = MinariStorage.read(data)
    obs_space, act_space = storage.observation_space, storage.action_space
    errors: list[str] = []
    names: list[str] = []
    total_steps = 0
    try:
        with h5py.File(main, "r") as f:
            names = list(f)
            expected = [f"episode_{i}" for i in range(len(names))]
            if sorted(names, key=lambda s: int(s.split("_")[1])) != expected:
                errors.append(f"episode groups {names[:3]}... are not episode_0..episode_{len(names) - 1}")
            for i in range(len(names)):
                g = f[f"episode_{i}"]
                T = int(g["rewards"].shape[0])
                total_steps += T
                where = f"episode_{i}"
                if int(g.attrs["id"]) != i or int(g.attrs["seed"]) != card.episode_seed(i) or int(g.attrs["total_steps"]) != T:
                    errors.append(f"{where}: attrs id={g.attrs['id']} seed={g.attrs['seed']} total_steps={g.attrs['total_steps']}, "
                                  f"expected {i}, {card.episode_seed(i)}, {T}")
                if not 1 <= T <= card.episode_length:
                    errors.append(f"{where}: {T} steps, expected 1..{card.episode_length}")
                ends = g["terminations"][()] | g["truncations"][()]
                if len(ends) != T or not ends[-1] or ends[:-1].any():
                    errors.append(f"{where}: the episode must end (terminated or truncated) at its last step and only there")
                errors += _check_tree(g["observations"], obs_space, T + 1, f"{where}/observations")
                errors += _check_tree(g["actions"], act_space, T, f"{where}/actions")
                if "infos" in g:
                    for key, ds in g["infos"]["state"].items():
                        if len(ds) != T + 1:
                            errors.append(f"{where}/infos/state/{key}: {len(ds)} rows, expected {T + 1}")
    except (OSError, KeyError, ValueError) as e:  # a corrupted file fails to decode
        errors.append(f"reading {main} failed: {e}")
    count_ok = len(names) == card.num_episodes == meta["total_episodes"] and total_steps == meta["total_steps"]
    report.add("counts", count_ok, f"{len(names)} episodes / {total_steps} steps in the file, {meta['total_episodes']} / "
                                   f"{meta['total_steps']} in metadata.json, {card.num_episodes} episodes in the card")
    report.add("episodes and spaces", not errors, "; ".join(errors[:5]) + (f" (+{len(errors) - 5} more)" if len(errors) > 5 else "") or
               "boundaries consistent; every observation and action in its space")
    _check_splits(card, cards, report)
    return report


def _check_splits(card: DatasetCard, cards: list[DatasetCard] | None, report: VerifyReport) -> None:
    if cards is None:
        try:
            cards = list_cards(card.path.parent)
        except Exception:  # noqa: BLE001 — a broken sibling card must not hide this dataset's checks
            cards = []
    others = [c for c in cards if c.env_id == card.env_id and c.split != card.split]
    problems, notes = [], []
    mine = set(range(card.seed, card.seed + card.num_episodes))
    my_levels = _level_ids(card)
    for other in others:
        same_kwarg = card.env_kwargs.get("split") == other.env_kwargs.get("split")
        shared = mine & set(range(other.seed, other.seed + other.num_episodes))
        if same_kwarg and shared:
            problems.append(f"{other.name} ({other.split}) plays the same split kwarg with {len(shared)} shared seeds")
        levels = _level_ids(other) if other.layout_key == card.layout_key else None
        if my_levels is not None and levels is not None:
            common = my_levels & levels
            if common:
                problems.append(f"{other.name} shares {len(common)} levels (same {card.layout_key} at step 0)")
            notes.append(f"{other.name}: levels disjoint ({len(my_levels)} vs {len(levels)} distinct)")
        else:
            notes.append(f"{other.name}: card seeds/splits disjoint")
    detail = "; ".join(problems) if problems else ("; ".join(notes) or "no other split of this env has a card")
    report.add("splits", not problems, detail)
