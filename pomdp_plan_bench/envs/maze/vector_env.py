"""`MemoryMaze2DVectorEnv`: the native batched MemoryMaze2D (numpy over all envs at once).

Every sub-env owns a `np.random.Generator` seeded exactly as a single `MemoryMaze2DEnv` would be
(`reset(seed=s)` gives env i the seed s + i, as `SyncVectorEnv` does), and resets go through the same
`core.start_episode`, so rollouts equal the single env's (and `make_vec(..., "sync")`'s) under the
same seeds, infos included. Resets (maze generation, the plan-mode burn-in) loop in Python over the
envs being reset; a step is a fixed number of numpy operations over the whole batch, plus one
`core.GoalDraw` call for each explore-mode env that reached its goal.
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from pomdp_plan_bench.envs.maze import core
from pomdp_plan_bench.envs.maze.env import (
    VECTOR_RENDER_MODES,
    check_obs_format,
    format_context,
    format_views,
    observation_space,
)
from pomdp_plan_bench.envs.maze.render import render_ansi, render_rgb
from pomdp_plan_bench.errors import EpisodeFinished, InvalidAction, InvalidEnvArgument, reject_unknown_kwargs


class MemoryMaze2DVectorEnv(gym.vector.VectorEnv):
    """`num_envs` MemoryMaze2D envs stepped together; see `MemoryMaze2DEnv` for the task.

    Takes the single env's kwargs plus `num_envs` and `autoreset_mode` (an `AutoresetMode` or its
    string value). The default, `NEXT_STEP`, is gymnasium 1.x's: the step after a sub-env ends
    resets it (its action is ignored; reward 0, not terminated or truncated; the reset's info, such as
    `info["context"]`, is merged in). `SAME_STEP` resets at once and puts the last observation and
    info in `info["final_obs"]` / `info["final_info"]`; `DISABLED` leaves resets to the caller
    (`reset(options={"reset_mask": mask})`). Observations are `{"view": (B,v,v,3), "goal": (B,v,v,3)}`
    uint8 (or (B, v*v*3) with `obs_format`), fresh arrays each call; `max_episode_steps` (which
    `make_vec` passes from the spec) truncates explore episodes as the single env's TimeLimit does; infos follow `VectorEnv._add_info` (each key with a `_key` mask).
    A `step` before every sub-env has been reset once raises `EpisodeFinished`, as the single env does.
    """

    metadata: dict[str, Any] = {
        "render_modes": list(VECTOR_RENDER_MODES),
        "render_fps": 10,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    expert_entry_point = None  # the expert drives single envs (the collector uses those)

    def __init__(
        self,
        num_envs: int = 1,
        size: int = 9,
        view_size: int = 3,
        burn_in: int | None = None,
        goal_threshold: int | None = None,
        horizon: int | None = None,
        mode: str = "plan",
        split: str | None = "train",
        episode_length: int | None = None,
        expose_state: bool = False,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        obs_format: str = "image",
        max_episode_steps: int | None = None,
        **unknown: Any,
    ) -> None:
        name = type(self).__name__
        reject_unknown_kwargs(name, unknown)
        self.obs_format = check_obs_format(name, obs_format)
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise InvalidEnvArgument(f"{name}: num_envs={num_envs!r} is invalid; expected an int >= 1.")
        self.params = p = core.make_params(
            name, size, view_size, burn_in, goal_threshold, horizon, mode, split, episode_length
        )
        if render_mode == "human":
            raise InvalidEnvArgument(
                f"{name}: render_mode='human' is not supported by the vector env (one window "
                "cannot show a batch); watch a single env, gymnasium.make(id, render_mode='human'), "
                "or take render_mode='rgb_array' frames, one per sub-env."
            )
        if render_mode is not None and render_mode not in VECTOR_RENDER_MODES:
            raise InvalidEnvArgument(
                f"{name}: render_mode={render_mode!r} is not one of {VECTOR_RENDER_MODES} or None."
            )
        if not isinstance(expose_state, (bool, np.bool_)):
            raise InvalidEnvArgument(f"{name}: expose_state={expose_state!r} is not a bool; pass True or False.")
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise InvalidEnvArgument(
                f"{name}: autoreset_mode={autoreset_mode!r} is not one of {[m.value for m in AutoresetMode]}."
            ) from None
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.num_envs = n = int(num_envs)
        self.render_mode = render_mode
        self.single_observation_space = observation_space(p.view_size, self.obs_format)
        self.single_action_space = gym.spaces.Discrete(4)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._expose_state = bool(expose_state)
        self._explore = p.mode == "explore"
        self._limit = p.episode_length if self._explore else p.horizon
        # make_vec passes the spec's max_episode_steps: the single env's TimeLimit, applied here.
        if max_episode_steps is not None:
            if (
                isinstance(max_episode_steps, bool)
                or not isinstance(max_episode_steps, (int, np.integer))
                or max_episode_steps < 1
            ):
                raise InvalidEnvArgument(f"{name}: max_episode_steps={max_episode_steps!r} is not an int >= 1.")
            if not self._explore and max_episode_steps < p.horizon:
                raise InvalidEnvArgument(
                    f"{name}: max_episode_steps={max_episode_steps} would cut plan-mode episodes, "
                    f"which last up to {p.horizon} steps after reset (the scored task); drop it, "
                    f"pass one >= {p.horizon}, or use mode='explore'."
                )
            self._limit = min(self._limit, int(max_episode_steps))
        cells, v = p.cells, p.view_size
        self._l1 = core.l1_matrix(p.size).ravel()  # (cells * cells,)
        self._next = np.zeros((n, cells, 4), dtype=np.int64)
        self._views = np.zeros((n * cells, v, v, 3), dtype=np.uint8)
        self._next_flat = self._next.reshape(-1)
        self._base4 = np.arange(n, dtype=np.int64) * (cells * 4)
        self._base = np.arange(n, dtype=np.int64) * cells
        self._pos = np.zeros(n, dtype=np.int64)
        self._goal = np.zeros(n, dtype=np.int64)
        self._goal_view = np.zeros((n, v, v, 3), dtype=np.uint8)
        self._t = np.zeros(n, dtype=np.int64)
        self._map_index = np.full(n, -1, dtype=np.int64)
        self._needs_reset = np.ones(n, dtype=bool)
        self._started = False  # step before the first reset raises, as in MemoryMaze2DEnv
        self._tables: list[core.MazeTables | None] = [None] * n
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._draws: list[core.GoalDraw | None] = [None] * n

    # --- resets: a Python loop over the envs being reset ---
    def _reset_one(self, i: int, seed: int | None) -> dict[str, Any]:
        """Reset sub-env `i` exactly as MemoryMaze2DEnv.reset(seed=seed) would; returns its info."""
        p = self.params
        if seed is not None or self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random(seed)
        rng = self._rngs[i]
        assert rng is not None
        start = core.start_episode(rng, p, seed)
        tables = start.tables
        self._tables[i] = tables
        self._next[i] = tables.next_cell
        self._views[i * p.cells : (i + 1) * p.cells] = tables.views
        self._pos[i], self._goal[i], self._map_index[i] = start.cell, start.goal, start.map_index
        self._goal_view[i] = tables.views[start.goal]
        self._t[i] = 0
        self._draws[i] = start.draw
        self._needs_reset[i] = False
        info: dict[str, Any] = {"distance": int(self._l1[start.goal * p.cells + start.cell])}
        if not self._explore:
            info["context"] = format_context(core.make_context(start), self.obs_format)
        if self._expose_state:
            info["state"] = core.hidden_state(tables, start.cell, start.goal, start.map_index)
        return info

    def _observations(self, cells: np.ndarray) -> dict[str, np.ndarray]:
        if self.obs_format != "image":
            return {
                "view": format_views(self._views[self._base + cells], self.obs_format),
                "goal": format_views(self._goal_view, self.obs_format).copy(),
            }
        return {"view": self._views[self._base + cells], "goal": self._goal_view.copy()}

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(cast("list[int | None]", seed))
            if len(seeds) != n:
                raise InvalidEnvArgument(
                    f"{type(self).__name__}.reset: got {len(seeds)} seeds for {n} envs; "
                    "pass one int, None, or a list of num_envs seeds."
                )
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise InvalidEnvArgument(
                f"{type(self).__name__}.reset: unknown option(s) {sorted(options)}; only 'reset_mask' is accepted."
            )
        if mask is None:
            mask = np.ones(n, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_:
                raise InvalidEnvArgument(
                    f"{type(self).__name__}.reset: reset_mask must be a ({n},) bool array, "
                    f"got shape {mask.shape} dtype {mask.dtype}."
                )
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(mask).tolist():
            infos = self._add_info(infos, self._reset_one(i, seeds[i]), i)
        self._started = all(tables is not None for tables in self._tables)
        return self._observations(self._pos), infos

    # --- step: numpy over the batch ---
    def _check_actions(self, actions: Any) -> np.ndarray:
        a = np.asarray(actions)
        if a.shape != (self.num_envs,) or a.dtype.kind not in "iu":
            raise InvalidAction(
                f"{type(self).__name__}: actions must be a ({self.num_envs},) integer array with "
                f"values in [0, 4); got shape {a.shape} dtype {a.dtype}."
            )
        if a.min() < 0 or a.max() > 3:
            bad = int(np.flatnonzero((a < 0) | (a > 3))[0])
            raise InvalidAction(
                f"{type(self).__name__}: actions[{bad}]={a[bad]} is outside [0, 4) (0 up, 1 down, 2 left, 3 right)."
            )
        return a

    def step(self, actions: Any) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise EpisodeFinished(
                f"{type(self).__name__}.step called before every env was reset; call reset() "
                "(without a reset_mask) to start the episodes."
            )
        a = self._check_actions(actions)
        p = self.params
        pending = self._needs_reset
        resetting: list[int] = []
        reset_infos: list[dict[str, Any]] = []
        if pending.any():
            if self.autoreset_mode is AutoresetMode.NEXT_STEP:
                resetting = np.flatnonzero(pending).tolist()
                reset_infos = [self._reset_one(i, None) for i in resetting]
            elif self.autoreset_mode is AutoresetMode.DISABLED:
                bad = np.flatnonzero(pending).tolist()
                raise EpisodeFinished(
                    f"{type(self).__name__}: envs {bad} ended and autoreset_mode is DISABLED; "
                    "call reset(options={'reset_mask': mask}) first."
                )
        pos = self._pos
        nxt = self._next_flat[self._base4 + pos * 4 + a]  # (B,)
        if resetting:
            nxt[resetting] = pos[resetting]  # a reset env ignores this step's action
        t = self._t
        t += 1
        if resetting:
            t[resetting] = 0
        reached = nxt == self._goal
        timed_out = t >= self._limit
        if self._explore:
            rewards = reached.astype(np.float64)
            if reached.any():
                self._redraw_goals(np.flatnonzero(reached), nxt)
            dist = self._l1[self._goal * p.cells + nxt]
            terminations = np.zeros(self.num_envs, dtype=bool)
            truncations = timed_out
        else:
            dist = self._l1[self._goal * p.cells + nxt]
            bump = nxt == pos
            if resetting:
                bump[resetting] = False
            rewards, terminations, truncations = core.plan_outcome(reached, bump, timed_out, dist, p.size)
        self._pos = nxt
        if resetting:
            rewards[resetting] = 0.0  # already 0: the reset env did not move; kept explicit
        ended = terminations | truncations
        self._needs_reset = ended
        obs = self._observations(nxt)
        infos: dict[str, Any] = {"distance": dist, "_distance": np.ones(self.num_envs, dtype=bool)}
        if self._expose_state:
            self._add_state(infos)
        for i, info in zip(resetting, reset_infos):
            infos = self._add_info(infos, info, i)
        if self.autoreset_mode is AutoresetMode.SAME_STEP and ended.any():
            infos, obs = self._same_step_reset(np.flatnonzero(ended).tolist(), obs, infos)
        return obs, rewards, terminations, truncations, infos

    def _redraw_goals(self, rows: np.ndarray, cells: np.ndarray) -> None:
        """New far goals for the envs `rows` that just reached theirs (a few a step: a Python loop)."""
        p = self.params
        for i in rows.tolist():
            goal = self._draws[i](int(cells[i]))
            self._goal[i] = goal
            self._goal_view[i] = self._views[i * p.cells + goal]

    def _add_state(self, infos: dict[str, Any]) -> None:
        p, n = self.params, self.num_envs
        ones = np.ones(n, dtype=bool)
        layouts = [tb.layout for tb in self._tables]  # type: ignore[union-attr]
        state = {
            "agent": np.stack(np.divmod(self._pos, p.size), axis=1),
            "_agent": ones.copy(),
            "goal": np.stack(np.divmod(self._goal, p.size), axis=1),
            "_goal": ones.copy(),
            "walls": np.stack([lay.walls for lay in layouts]),
            "_walls": ones.copy(),
            "colors": np.stack([lay.colors for lay in layouts]),
            "_colors": ones.copy(),
            "map_index": self._map_index.copy(),
            "_map_index": ones.copy(),
        }
        infos["state"], infos["_state"] = state, ones.copy()

    def _same_step_reset(
        self, ended: list[int], obs: dict[str, np.ndarray], infos: dict[str, Any]
    ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        new_infos: dict[str, Any] = {}
        finals = {}
        for i in range(self.num_envs):
            if i not in ended:
                continue
            final_obs = {key: value[i].copy() for key, value in obs.items()}
            final_info = _unbatch_info(infos, i)
            finals[i] = (final_obs, final_info)
        # The reset infos replace the ended envs' step infos, as SyncVectorEnv does.
        for i in range(self.num_envs):
            if i in finals:
                new_infos = self._add_info(new_infos, {"final_obs": finals[i][0], "final_info": finals[i][1]}, i)
                new_infos = self._add_info(new_infos, self._reset_one(i, None), i)
            else:
                new_infos = self._add_info(new_infos, _unbatch_info(infos, i), i)
        return new_infos, self._observations(self._pos)

    def render(self) -> tuple[Any, ...] | None:
        """One frame per sub-env (an RGB array or a string, by render_mode)."""
        if self.render_mode is None:
            gym.logger.warn(f"{type(self).__name__}.render called without a render_mode.")
            return None
        size, frames = self.params.size, []
        for i, tables in enumerate(self._tables):
            if tables is None:
                raise InvalidEnvArgument(f"{type(self).__name__}.render: call reset() first.")
            agent, goal = divmod(int(self._pos[i]), size), divmod(int(self._goal[i]), size)
            frames.append(
                render_ansi(tables.layout, agent, goal)
                if self.render_mode == "ansi"
                else render_rgb(tables.layout, agent, goal, self.params.view_size)
            )
        return tuple(frames)


def _unbatch_info(infos: dict[str, Any], i: int) -> dict[str, Any]:
    """Env `i`'s info out of a batched info dict (the keys its `_key` mask marks)."""
    out: dict[str, Any] = {}
    for key, value in infos.items():
        if key.startswith("_") or not infos.get(f"_{key}", np.zeros(i + 1, dtype=bool))[i]:
            continue
        if isinstance(value, dict):
            out[key] = _unbatch_info(value, i)
        else:
            item = value[i]
            out[key] = item.item() if isinstance(item, np.generic) and key == "distance" else item
    return out
