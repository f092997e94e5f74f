"""The context/plan window sampler: batches of `WindowBatch` cut from episodes held in memory.

All episodes are concatenated into one flat array (observations (N, D), actions (N', ...)) with
episode offsets; a batch is pure index arithmetic plus one fancy-indexing gather per field, never a
Python loop over steps or windows.

Burn-in rules (the paper's): a window lies inside one episode. A window is a plan start p in an
episode with T actions: the plan is o_p..o_{p+H-1} with actions a_p..a_{p+H-1} (so p + H <= T),
the context the L steps before it, o_{p-L}..o_{p-1} with their actions. Where p < L (a window
near the episode start) the context is shorter: it is left-padded with zeros and `mask` is False
there. p >= min_context, so every window has at least that many real context steps. Windows are
drawn uniformly over all valid (episode, p) pairs.

Goal (option `goal`):
* "hindsight" (default, for goal-conditioned planning): the flattened observation, without the
  Dict key `goal_key`, that the plan's last action leads to, o_{p+H}: the place the plan actually
  reaches. For the maze that is the 3x3 view at the plan's end.
* "dataset": the observation's own goal field (`goal_key`, e.g. the maze's goal) at the plan start o_p.
* "none": no goal (G = 0), for tasks without one.

Stopping at the goal (option `stop_at_goal`, with goal="dataset"): the expert's goal field changes
the step it reaches its goal (explore mode then draws a new one), so a plan window that runs past
that step would follow a goal the planner was never given. With `stop_at_goal=True` a plan ends
where its goal is reached, as a plan-mode episode does: every later plan step repeats the
observation at the goal (with the plan's goal field), and `plan_mask` is False for the actions
from there on, which are undefined.

Plan starts (option `plan_starts`): "any" (default) draws p uniformly as above; "new_goal" only
where a new goal appears (goal_field[p] != goal_field[p-1]), the moment a plan-mode episode starts
from: the expert has walked to earlier goals for the context and a fresh far goal was just drawn;
"context_goal" only those "new_goal" starts whose goal view is one of the window's L context views
(the goal cell was visited in the context): the plan-mode rule of the maze ids, whose goal is drawn
among the burn-in's cells so that the context suffices to reach it (docs/envs/maze.md);
"episode_end" only p = T - H, the plan being the episode's last H steps: where a plan-mode episode
of a task that ends when the expert's run ends starts (Blind Color Matching: the context is the
expert run up to T - H, the plan the steps that place the last cube).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import h5py
import numpy as np

from pomdp_plan_bench.data.flat import common_dtype, flatten_observations, obs_keys
from pomdp_plan_bench.data.windows import WindowBatch
from pomdp_plan_bench.errors import DataSourceError, InvalidDataArgument, PomdpBenchError

GOALS: tuple[str, ...] = ("hindsight", "dataset", "none")
PLAN_STARTS: tuple[str, ...] = ("any", "new_goal", "context_goal", "episode_end")
# Fixed odd weights that hash a uint8 row to one uint64 (the "context_goal" membership test).
_ROW_HASH_SEED = 0x9E3779B97F4A7C15


@dataclass(frozen=True)
class EpisodeArrays:
    """Every episode of a dataset, concatenated."""

    obs: np.ndarray  # (N_obs, D) uint8 or float32: each episode's T+1 flattened observations, in episode order
    actions: np.ndarray  # (N_act,) int64 or (N_act, A) float32: each episode's T actions
    obs_offsets: np.ndarray  # (E+1,) int64: episode e's observations are obs[obs_offsets[e]:obs_offsets[e+1]]
    act_offsets: np.ndarray  # (E+1,) int64: likewise for actions
    hindsight: np.ndarray  # (N_obs, G_h) observations without the goal key (the hindsight goal source)
    goal_field: np.ndarray | None  # (N_obs, G_d) the goal key, None if the observation has none
    discrete: bool  # actions are Discrete indices
    goal_columns: np.ndarray | None = None  # (G_d,) the goal key's columns in `obs`, None without one

    @property
    def num_episodes(self) -> int:
        return int(len(self.act_offsets) - 1)

    @property
    def lengths(self) -> np.ndarray:
        """(E,) actions per episode."""
        return np.diff(self.act_offsets)


def _data_path(source: Any) -> Path:
    """The data/ folder of a MinariDataset, a dataset id or a path."""
    storage = getattr(source, "storage", None) or getattr(source, "_data", None)
    if storage is not None:
        return Path(storage.data_path)
    path = Path(source)
    if path.is_dir():
        return path / "data" if (path / "data").is_dir() else path
    from pomdp_plan_bench.data.collector import dataset_dir

    data = dataset_dir(str(source)) / "data"
    if not (data / "main_data.hdf5").is_file():
        raise DataSourceError(
            f"dataset {source!r} is not built (no {data / 'main_data.hdf5'}); build it from its card with "
            "`pomdp-bench collect NAME` (`pomdp-bench datasets list` names the cards), or check MINARI_DATASETS_PATH."
        )
    return data


def _read(node: h5py.Group | h5py.Dataset) -> Any:
    if isinstance(node, h5py.Group):
        return {k: node[k][()] for k in node}
    return node[()]


def load_arrays(source: Any, episodes: range | list[int] | None = None, goal_key: str = "goal") -> EpisodeArrays:
    """Read a dataset's episodes (all, or `episodes`) into one `EpisodeArrays`.

    source: a MinariDataset, a dataset id, or the dataset's folder.
    """
    from minari.dataset.minari_storage import MinariStorage

    data = _data_path(source)
    try:
        return _load_arrays(data, MinariStorage.read(data), episodes, goal_key)
    except (PomdpBenchError, MemoryError):
        raise
    except Exception as e:  # noqa: BLE001 — Minari/h5py fail in many ways on a damaged dataset; name it once
        raise DataSourceError(
            f"the dataset at {data.parent} cannot be read ({type(e).__name__}: {e}); check it with "
            "`pomdp-bench datasets verify NAME` and rebuild it with `pomdp-bench collect NAME --overwrite`."
        ) from None


def _load_arrays(data: Path, storage: Any, episodes: range | list[int] | None, goal_key: str) -> EpisodeArrays:
    obs_space, act_space = storage.observation_space, storage.action_space
    keys = obs_keys(obs_space)
    dtype = common_dtype(obs_space)
    hind_keys = obs_keys(obs_space, exclude=(goal_key,))
    has_goal = isinstance(obs_space, gym.spaces.Dict) and goal_key in obs_space.spaces
    discrete = isinstance(act_space, gym.spaces.Discrete)
    ids = range(storage.total_episodes) if episodes is None else episodes
    obs_parts, act_parts = [], []
    with h5py.File(data / "main_data.hdf5", "r") as f:
        for i in ids:
            group = f[f"episode_{i}"]
            obs_parts.append(flatten_observations(_read(group["observations"]), obs_space, keys, dtype))
            act_parts.append(np.asarray(group["actions"][()]))
    obs = np.concatenate(obs_parts) if obs_parts else np.zeros((0, 0), dtype)
    actions = np.concatenate(act_parts)
    actions = actions.astype(np.int64 if discrete else np.float32, copy=False)
    obs_offsets = np.concatenate([[0], np.cumsum([len(o) for o in obs_parts])]).astype(np.int64)
    act_offsets = np.concatenate([[0], np.cumsum([len(a) for a in act_parts])]).astype(np.int64)
    if isinstance(obs_space, gym.spaces.Dict):
        # Column ranges of each key inside the flat observation, to cut the goal sources out of it.
        names = cast("list[str]", keys)  # a Dict space's keys are all names
        widths = {k: math.prod(obs_space.spaces[k].shape or ()) for k in names}
        starts = dict(zip(names, np.concatenate([[0], np.cumsum([widths[k] for k in names])])))
        hind_cols = (
            np.concatenate([np.arange(starts[k], starts[k] + widths[k]) for k in cast("list[str]", hind_keys)])
            if hind_keys
            else np.zeros(0, int)
        )
        contiguous = len(hind_cols) > 0 and np.array_equal(
            hind_cols, np.arange(hind_cols[0], hind_cols[0] + len(hind_cols))
        )
        # A column slice is a view (no copy of the whole dataset); the maze's "view" key is one.
        hindsight = obs[:, hind_cols[0] : hind_cols[0] + len(hind_cols)] if contiguous else obs[:, hind_cols]
        goal_columns: np.ndarray | None = None
        goal_field: np.ndarray | None = None
        if has_goal:
            goal_columns = np.arange(starts[goal_key], starts[goal_key] + widths[goal_key])
            goal_field = obs[:, goal_columns[0] : goal_columns[-1] + 1]
    else:
        hindsight, goal_field, goal_columns = obs, None, None
    return EpisodeArrays(obs, actions, obs_offsets, act_offsets, hindsight, goal_field, discrete, goal_columns)


def _row_hashes(rows: np.ndarray, chunk: int = 1 << 20) -> np.ndarray:
    """(N,) uint64: a fixed random linear hash of each row of `rows` (N, D), wrapping mod 2**64.

    Equal rows hash equally; two different rows collide with probability about 2**-64.
    """
    weights = np.random.default_rng(_ROW_HASH_SEED).integers(1, 2**63, size=rows.shape[1], dtype=np.uint64) | 1
    out = np.empty(len(rows), dtype=np.uint64)
    for lo in range(0, len(rows), chunk):  # chunks bound the (chunk, D) uint64 temporary
        out[lo : lo + chunk] = rows[lo : lo + chunk].astype(np.uint64) @ weights
    return out


class WindowSampler:
    """Seeded, reproducible batches of context/plan windows (see the module docstring for the rules)."""

    def __init__(
        self,
        arrays: EpisodeArrays,
        context_length: int,
        plan_horizon: int,
        seed: int | np.random.SeedSequence | None = None,
        min_context: int = 1,
        goal: str = "hindsight",
        stop_at_goal: bool = False,
        plan_starts: str = "any",
    ) -> None:
        if context_length < 1 or plan_horizon < 1:
            raise InvalidDataArgument(f"context_length={context_length} and plan_horizon={plan_horizon} must be >= 1.")
        if not 0 <= min_context <= context_length:
            raise InvalidDataArgument(f"min_context={min_context} must lie in [0, context_length={context_length}].")
        if goal not in GOALS:
            raise InvalidDataArgument(f"goal={goal!r} is not one of {GOALS}.")
        if goal == "dataset" and arrays.goal_field is None:
            raise InvalidDataArgument(
                "goal='dataset' but the observations have no goal field; use goal='hindsight' or 'none'."
            )
        if stop_at_goal and (goal != "dataset" or arrays.goal_columns is None):
            raise InvalidDataArgument(
                f"stop_at_goal=True needs goal='dataset' and observations with a goal field (got goal={goal!r}); "
                "it cuts plans where the dataset's goal field changes."
            )
        if plan_starts not in PLAN_STARTS:
            raise InvalidDataArgument(f"plan_starts={plan_starts!r} is not one of {PLAN_STARTS}.")
        if plan_starts in ("new_goal", "context_goal") and arrays.goal_field is None:
            raise InvalidDataArgument(
                f"plan_starts={plan_starts!r} needs observations with a goal field; use plan_starts='any'."
            )
        goal_width = 0 if arrays.goal_field is None else arrays.goal_field.shape[1]
        if plan_starts == "context_goal" and goal_width != arrays.hindsight.shape[1]:
            raise InvalidDataArgument(
                f"plan_starts='context_goal' compares the goal field with the context's views, but they are "
                f"{goal_width} and {arrays.hindsight.shape[1]} wide; use plan_starts='new_goal'."
            )
        self.stop_at_goal, self.plan_starts = stop_at_goal, plan_starts
        self.arrays, self.L, self.H = arrays, context_length, plan_horizon
        self.min_context, self.goal = min_context, goal
        self.rng = np.random.default_rng(seed)
        # Episode e has max(0, T_e - H - min_context + 1) plan starts p in [min_context, T_e - H].
        self.counts = np.maximum(arrays.lengths - plan_horizon - min_context + 1, 0)  # (E,)
        self.cum = np.concatenate([[0], np.cumsum(self.counts)]).astype(np.int64)  # (E+1,)
        # "new_goal" / "episode_end": the valid (episode, p) pairs, listed once ("any" draws from cum)
        self._starts: tuple[np.ndarray, np.ndarray] | None = None
        if plan_starts == "new_goal":
            self._starts = self._new_goal_starts()
        elif plan_starts == "context_goal":
            self._starts = self._context_goal_starts(*self._new_goal_starts())
        elif plan_starts == "episode_end":
            self._starts = self._episode_end_starts()
        if self.num_windows == 0:
            raise InvalidDataArgument(
                f"no episode is long enough for plan_horizon={plan_horizon} with min_context={min_context} "
                f"(longest episode: {int(arrays.lengths.max(initial=0))} steps) and plan_starts={plan_starts!r}; lower them."
            )

    def _new_goal_starts(self, chunk: int = 1 << 20) -> tuple[np.ndarray, np.ndarray]:
        """(episode, p) of every valid plan start where the goal field differs from the step before."""
        a = self.arrays
        gf = a.goal_field
        assert gf is not None  # plan_starts="new_goal" needs a goal field (checked in __init__)
        new = np.zeros(len(gf), dtype=np.bool_)  # new[i]: flat observation i has another goal than i - 1
        for lo in range(1, len(gf), chunk):  # chunks bound the (chunk, G) temporary
            hi = min(lo + chunk, len(gf))
            new[lo:hi] = (gf[lo:hi] != gf[lo - 1 : hi - 1]).any(axis=1)
        new[a.obs_offsets[:-1]] = True  # an episode starts with a fresh goal, whatever the previous one ended on
        flat = np.nonzero(new)[0]
        episode = np.searchsorted(a.obs_offsets, flat, side="right") - 1
        p = flat - a.obs_offsets[episode]
        ok = (p >= self.min_context) & (p + self.H <= a.lengths[episode])
        return episode[ok].astype(np.int64), p[ok].astype(np.int64)

    def _context_goal_starts(self, episode: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The starts among (episode, p) whose goal field equals one of the L context observations' views."""
        a = self.arrays
        assert a.goal_field is not None  # checked in __init__
        flat = a.obs_offsets[episode] + p  # (S,)
        views = _row_hashes(a.hindsight)  # (N_obs,) one hash per observation's view
        goals = _row_hashes(a.goal_field[flat])  # (S,)
        seen = np.zeros(len(flat), dtype=np.bool_)
        for k in range(1, self.L + 1):  # context step p - k, inside the episode
            inside = p >= k
            seen[inside] |= views[flat[inside] - k] == goals[inside]
        return episode[seen], p[seen]

    def _episode_end_starts(self) -> tuple[np.ndarray, np.ndarray]:
        """(episode, T - H) of every episode long enough for a plan of H after min_context steps."""
        p = self.arrays.lengths.astype(np.int64) - self.H
        episode = np.nonzero(p >= self.min_context)[0]
        return episode.astype(np.int64), p[episode]

    @classmethod
    def from_dataset(
        cls,
        source: Any,
        context_length: int,
        plan_horizon: int,
        seed: int | None = None,
        min_context: int = 1,
        goal: str = "hindsight",
        goal_key: str = "goal",
        stop_at_goal: bool = False,
        plan_starts: str = "any",
    ) -> WindowSampler:
        """Load `source` (a MinariDataset, dataset id or folder) into memory and sample from it."""
        return cls(
            load_arrays(source, goal_key=goal_key),
            context_length,
            plan_horizon,
            seed,
            min_context,
            goal,
            stop_at_goal,
            plan_starts,
        )

    @property
    def num_windows(self) -> int:
        """How many distinct windows the dataset holds."""
        return int(self.cum[-1]) if self._starts is None else len(self._starts[0])

    def window_starts(self, batch_size: int) -> tuple[np.ndarray, np.ndarray]:
        """Draw (episode, plan start p) for a batch: (B,) int64 each."""
        if self._starts is not None:
            i = self.rng.integers(0, len(self._starts[0]), size=batch_size)
            return self._starts[0][i], self._starts[1][i]
        u = self.rng.integers(0, self.cum[-1], size=batch_size)
        episode = np.searchsorted(self.cum, u, side="right") - 1
        return episode, self.min_context + (u - self.cum[episode])

    def sample(self, batch_size: int) -> WindowBatch:
        """One batch of `batch_size` windows."""
        return self.gather(*self.window_starts(batch_size))

    def batches(self, batch_size: int) -> Iterator[WindowBatch]:
        """An endless stream of batches."""
        while True:
            yield self.sample(batch_size)

    def gather(self, episode: np.ndarray, p: np.ndarray) -> WindowBatch:
        """The windows with plan start `p` in episodes `episode` ((B,) each)."""
        a = self.arrays
        rel_ctx = p[:, None] - self.L + np.arange(self.L)  # (B, L) step index inside the episode
        mask = rel_ctx >= 0  # (B, L)
        rel_ctx = np.maximum(rel_ctx, 0)
        rel_plan = p[:, None] + np.arange(self.H)  # (B, H)
        # np.take, not a[idx]: the faster row gather of a 2-d array (benchmarks/sampler_speed.py).
        ctx_obs = np.take(a.obs, a.obs_offsets[episode][:, None] + rel_ctx, axis=0)  # (B, L, D) in the stored dtype
        ctx_act = np.take(a.actions, a.act_offsets[episode][:, None] + rel_ctx, axis=0)
        ctx_obs[~mask] = 0  # zero the padding before the float cast: cheaper on uint8
        ctx_act[~mask] = 0
        plan_obs = np.take(a.obs, a.obs_offsets[episode][:, None] + rel_plan, axis=0)  # (B, H, D)
        plan_act = np.take(a.actions, a.act_offsets[episode][:, None] + rel_plan, axis=0)
        if self.goal == "hindsight":
            # fancy indexing, not np.take: hindsight / goal_field are column views of `obs`, and np.take
            # would copy the whole strided view first, on every batch
            goal = a.hindsight[a.obs_offsets[episode] + p + self.H]  # o_{p+H}
        elif self.goal == "dataset":
            assert a.goal_field is not None  # goal="dataset" needs a goal field (checked in __init__)
            goal = a.goal_field[a.obs_offsets[episode] + p]
        else:
            goal = np.zeros((len(p), 0))
        plan_mask = self._hold_at_goal(plan_obs, goal) if self.stop_at_goal else None
        return WindowBatch(
            context_obs=ctx_obs.astype(np.float32, copy=False),
            context_actions=ctx_act,
            plan_obs=plan_obs.astype(np.float32, copy=False),
            plan_actions=plan_act,
            goal=goal.astype(np.float32, copy=False),
            mask=mask,
            plan_mask=plan_mask,
        )

    def _hold_at_goal(self, plan_obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Cut plans at their goal, in place: steps after the goal repeat it; returns the (B, H) action mask."""
        cols = self.arrays.goal_columns
        changed = (plan_obs[:, :, cols] != goal[:, None, :]).any(axis=2)  # (B, H): goal field differs from the plan's
        # j: the first step whose goal field differs, i.e. the step standing on the goal (H if none)
        j = np.where(changed.any(axis=1), changed.argmax(axis=1), self.H)
        steps = np.arange(self.H)
        held = steps[None, :] >= j[:, None]  # (B, H)
        rows = np.nonzero(held.any(axis=1))[0]
        if len(rows):
            at_goal = plan_obs[rows, j[rows]]  # (R, D): the observation on the goal cell
            at_goal[:, cols] = goal[rows]  # the goal it reached, not the next one explore mode drew
            plan_obs[rows] = np.where(held[rows, :, None], at_goal[:, None, :], plan_obs[rows])
        # the action at step j-1 leads onto the goal; those from j on are never taken
        return ~held
