"""`MemoryMaze2DEnv`: goal-conditioned navigation in a procedural grid maze seen through a 3x3 window."""

from __future__ import annotations

from dataclasses import replace
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.envs.limits import check_plan_time_limit
from pomdp_plan_bench.envs.maze import core
from pomdp_plan_bench.envs.maze.generator import MazeLayout
from pomdp_plan_bench.envs.maze.render import render_ansi, render_rgb
from pomdp_plan_bench.envs.window import HumanWindow
from pomdp_plan_bench.errors import EpisodeFinished, InvalidAction, InvalidEnvArgument, reject_unknown_kwargs

RENDER_MODES: tuple[str, ...] = ("human", "rgb_array", "ansi")
# The native vector env draws no window (B mazes in one pygame display): frames or text only.
VECTOR_RENDER_MODES: tuple[str, ...] = ("rgb_array", "ansi")
# "image": (v, v, 3) uint8; "flat": the paper's (v*v*3,) uint8 vectors; "flat_float": those scaled to
# float32 in [0, 1]. The flat ones are what RL libraries take as vectors (SB3 reads a (3, 3, 3) uint8 Box
# as an image, and its CNN cannot take a 3x3 one).
OBS_FORMATS: tuple[str, ...] = ("image", "flat", "flat_float")


def observation_space(view_size: int = 3, obs_format: str = "image") -> gym.spaces.Dict:
    """The Dict observation space of a MemoryMaze2D env with views of `view_size` in `obs_format`."""
    box: gym.spaces.Box
    if obs_format == "image":
        box = gym.spaces.Box(0, 255, (view_size, view_size, 3), np.uint8)
    elif obs_format == "flat":
        box = gym.spaces.Box(0, 255, (view_size * view_size * 3,), np.uint8)
    else:
        box = gym.spaces.Box(0.0, 1.0, (view_size * view_size * 3,), np.float32)
    return gym.spaces.Dict({"view": box, "goal": box})


def check_obs_format(name: str, obs_format: Any) -> str:
    """`obs_format` if it is one of OBS_FORMATS, else InvalidEnvArgument naming them."""
    if not isinstance(obs_format, str) or obs_format not in OBS_FORMATS:
        raise InvalidEnvArgument(
            f"{name}: obs_format={obs_format!r} is not one of {OBS_FORMATS}; use 'flat' or "
            "'flat_float' for RL libraries that take vectors (SB3), 'image' for (v, v, 3) views."
        )
    return obs_format


def format_views(views: np.ndarray, obs_format: str) -> np.ndarray:
    """(..., v, v, 3) uint8 views in `obs_format`: unchanged, (..., v*v*3) uint8, or that / 255 as float32."""
    if obs_format == "image":
        return views
    flat = views.reshape(*views.shape[:-3], -1)
    return flat if obs_format == "flat" else flat.astype(np.float32) * np.float32(1 / 255)


def flatten_observation(observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The paper's flat layout: each (..., v, v, 3) view becomes (..., v*v*3), row-major, RGB last.

    For a 3x3 view that is the (27,) vector of B.2 (cell (0,0) RGB, cell (0,1) RGB, ...). Works on a
    single observation, a batch from the vector env, and ``Context.observations`` alike.
    """
    return {key: value.reshape(*value.shape[:-3], -1) for key, value in observation.items()}


def format_observation(observation: dict[str, np.ndarray], obs_format: str) -> dict[str, np.ndarray]:
    """An "image"-format observation (or a batch of them) in `obs_format`."""
    return {key: format_views(np.asarray(value), obs_format) for key, value in observation.items()}


def format_context(context: Context, obs_format: str) -> Context:
    """A burn-in `Context` whose views are in `obs_format`, like the env's observations."""
    if obs_format == "image":
        return context
    return replace(context, observations=format_observation(context.observations, obs_format))


class FlattenMazeObservation(gym.ObservationWrapper):
    """Wraps a MemoryMaze2D env so observations are {"view": (v*v*3,), "goal": (v*v*3,)} uint8."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        space: Any = env.observation_space  # a MemoryMaze2D Dict space
        v = space["view"].shape[0]
        box = gym.spaces.Box(0, 255, (v * v * 3,), np.uint8)
        self.observation_space = gym.spaces.Dict({"view": box, "goal": box})

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return flatten_observation(observation)


class MemoryMaze2DEnv(gym.Env):
    """
    ## Description

    A simplified 2D Memory Maze (POMDiffuser, sec. 5.1 and appendix B.2; after Pasukonis et al.,
    2022). Each episode takes a procedurally generated grid maze (outer walls included in `size`,
    every floor cell reachable, loops so there is more than one route), with random wall colors and
    a random goal. The agent only sees the 3x3 neighbourhood around itself and must reach the cell
    whose 3x3 view equals the goal observation. The maze changes every episode, so an agent cannot
    memorize maps: it has to infer the layout from its own history (the burn-in context).

    ## Action Space

    `Discrete(4)`:

    | Num | Action | Effect                |
    |-----|--------|-----------------------|
    | 0   | up     | row - 1               |
    | 1   | down   | row + 1               |
    | 2   | left   | column - 1            |
    | 3   | right  | column + 1            |

    Actions are Python ints, numpy integers or 0-d integer arrays in [0, 4); anything else raises
    `InvalidAction`.

    ## Observation Space

    `Dict({"view": Box(0, 255, (3, 3, 3), uint8), "goal": Box(0, 255, (3, 3, 3), uint8)})`:
    `view` is the RGB 3x3 neighbourhood of the agent (rows top to bottom, columns left to right;
    the centre is the agent's own cell and shows the floor color, black; the agent is not drawn),
    `goal` is the 3x3 view at the goal cell, so `view == goal` exactly when the agent stands on the
    goal. Walls have one of 8 colors, chosen per wall cell from the seed. With `view_size > 3`, cells
    beyond the map show gray (96, 96, 96). The hidden state is never in the observation.

    `obs_format="flat"` gives the paper's flat layout, `{"view": Box(0, 255, (27,), uint8), "goal": ...}`
    (cell (0,0) RGB, cell (0,1) RGB, ...; also `flatten_observation(obs)` or the
    `FlattenMazeObservation` wrapper), and `obs_format="flat_float"` the same vectors as float32 in
    [0, 1]: vectors that RL libraries such as Stable-Baselines3 take with their default policy (SB3
    mistakes a (3, 3, 3) uint8 Box for an image). The context's views follow `obs_format`.

    ## Rewards

    * `mode="explore"`: 1 on reaching a goal, else 0.
    * `mode="plan"`: 1 on reaching the goal. Walking into a wall, or running past the planning
      horizon, ends the episode with the paper's eq. 12 reward `(2*size - L1(agent, goal)) / (2*size)`.

    ## Starting State

    The map: with a split, `reset(seed=s)` uses map `s % n_maps` of that split (train 5,000,
    validation 100, test 100; see `pomdp_plan_bench.envs.maze.splits`); with `split=None` the maze is
    generated from the seed. The 5,000 training maps are distinct wall layouts (from 9x9 up), and no
    validation or test map has a training map's wall layout. The start cell, burn-in targets and goal
    always come from the seed.
    In `mode="explore"` the agent starts on a random floor cell with a goal at L1 distance above
    `goal_threshold` (where no walkable cell is that far, the farthest walkable cells are the
    candidates). In `mode="plan"` (default) `reset` first runs the BFS expert in explore dynamics for
    `burn_in` steps (walking shortest paths to random far goals) and returns them as
    `info["context"]`, a `Context` with observations `{"view": (N,3,3,3), "goal": (N,3,3,3)}` uint8
    (the goal the expert was walking to at each step) and actions (N,) int64. Then it draws the goal
    to plan for **among the cells the agent stood on during the burn-in**, at L1 distance above
    `goal_threshold` from the agent, uniformly. A burn-in that ends with no cell it stood on that far
    (about 4 in 10 on 9x9, 1 in 40 on 15x15) is redrawn, start cell and walk, from the same generator
    (up to 64 times; then the farthest cells it stood on are the candidates).
    So every plan-mode goal is solvable from memory by construction, as the paper chose its burn-in
    for (B.2: "approximately 100 frames are sufficient to solve any goal location"): the goal's view
    is one of the context's views, and the walked trajectory is a route to it over floor the context
    showed. With `burn_in=0` the goal is drawn over the whole maze, as in explore mode.

    ## Episode End

    * `mode="explore"`: reaching a goal draws a new far goal; walking into a wall leaves the agent
      in place; truncated after `episode_length` steps; never terminated.
    * `mode="plan"`: terminated on reaching the goal (reward 1) or walking into a wall (eq. 12);
      truncated after `horizon` steps (eq. 12).
    A `step` after the episode ended raises `EpisodeFinished`.

    `info["distance"]` is the L1 distance from the agent to the current goal after every reset and
    step (the final distance for scoring). With `expose_state=True`, `info["state"]` holds the hidden
    state: `agent` and `goal` (row, col), `walls` (size, size) bool, `colors` (size, size, 3) uint8 and
    `map_index` (-1 for `split=None`).

    ## Arguments

    * `size` (int, odd, 5 .. 31; default 9): maze side including the outer walls. Memory and reset time
      grow as size**4 (about 100 MB at 31). The validation and test splits need size >= 9 (a 5x5 maze has
      one wall layout, a 7x7 a few hundred, so eval maps outside the training maps cannot be drawn).
    * `view_size` (int, odd; default 3): side of the square view.
    * `burn_in` (int >= 0): plan-mode context length (default 100 for 9x9, 300 for 15x15).
    * `goal_threshold` (int >= 0): goals are drawn at L1 distance > this (default 8 for 9x9, 12 for 15x15).
    * `horizon` (int >= 1): plan-mode step budget (default 64 for 9x9, 128 for 15x15; the paper does
      not state it, this is the suite's choice).
    * `mode` ("plan" or "explore"; default "plan").
    * `split` ("train", "validation", "test" or None; default "train").
    * `episode_length` (int >= 1): explore-mode episode length (default 5,000 for 9x9, 10,000 for 15x15).
    * `expose_state` (bool; default False): put the hidden state in `info["state"]`.
    * `render_mode` (None, "human", "rgb_array" or "ansi"): "rgb_array" is the whole map seen from
      above, (16 * size, 16 * size, 3) uint8 (agent: white square, goal: white ring, the agent's view
      outlined); "ansi" the map as text; "human" shows the "rgb_array" frame in a pygame window after
      every reset and step, at `metadata["render_fps"]` (10) steps a second (needs pygame:
      `pip install "pomdp-plan-bench[human]"`).
    * `obs_format` ("image", "flat" or "flat_float"; default "image"): the layout of the views.

    Other sizes scale the defaults between the 9x9 and 15x15 values (`core.default_params`).

    ## Registered Configurations

    * `MemoryMaze2D-9x9-v2`: size 9, burn-in 100, goal threshold 8, horizon 64.
    * `MemoryMaze2D-15x15-v1`: size 15, burn-in 300, goal threshold 12, horizon 128.
    * `MemoryMaze2D-9x9-LongHorizon-v2`: size 9, burn-in 100, goal threshold 5, horizon 256.

    `gymnasium.make_vec(id, num_envs, vectorization_mode="vector_entry_point")` gives the native
    batched `MemoryMaze2DVectorEnv`, whose rollouts equal this env's under the same seeds.

    ## Version History

    * The first release: 9x9-v2, 15x15-v1 and 9x9-LongHorizon-v2. The plan-mode goal is drawn among
      the burn-in's cells and the training maps are distinct wall layouts; the earlier versions, never
      released, are removed (docs/versions.md).
    """

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 10}
    expert_entry_point = "pomdp_plan_bench.experts.maze_bfs:MazeBFSExpert"

    def __init__(
        self,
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
        obs_format: str = "image",
        **unknown: Any,
    ) -> None:
        name = type(self).__name__
        reject_unknown_kwargs(name, unknown)
        self.params = core.make_params(
            name, size, view_size, burn_in, goal_threshold, horizon, mode, split, episode_length
        )
        self.obs_format = check_obs_format(name, obs_format)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise InvalidEnvArgument(f"{name}: render_mode={render_mode!r} is not one of {RENDER_MODES} or None.")
        if not isinstance(expose_state, (bool, np.bool_)):
            raise InvalidEnvArgument(f"{name}: expose_state={expose_state!r} is not a bool; pass True or False.")
        self.render_mode = render_mode
        self._window = HumanWindow(name, self.metadata["render_fps"]) if render_mode == "human" else None
        self.observation_space = observation_space(self.params.view_size, self.obs_format)
        self.action_space = gym.spaces.Discrete(4)
        self._expose_state = bool(expose_state)
        self._explore = self.params.mode == "explore"
        self._limit = self.params.episode_length if self._explore else self.params.horizon
        self._l1 = core.l1_lists(self.params.size)
        self._tables: core.MazeTables | None = None
        self._done = True  # no episode yet: step before reset raises EpisodeFinished
        self._t = 0
        self._cell = self._goal = 0
        self._map_index = -1

    # --- privileged accessors (the expert, the oracle and probing use them) ---
    @property
    def layout(self) -> MazeLayout:
        return self._require_tables().layout

    @property
    def agent_cell(self) -> int:
        """The agent's flat cell index ``row * size + col``."""
        return self._cell

    @property
    def goal_cell(self) -> int:
        """The current goal's flat cell index."""
        return self._goal

    @property
    def agent_position(self) -> tuple[int, int]:
        return divmod(self._cell, self.params.size)

    @property
    def goal_position(self) -> tuple[int, int]:
        return divmod(self._goal, self.params.size)

    @property
    def map_index(self) -> int:
        """The split map in use (-1 for split=None)."""
        return self._map_index

    @property
    def next_cell_table(self) -> list[tuple[int, ...]]:
        """``table[cell][action]`` is the cell the action leads to (the same cell into a wall)."""
        return self._require_tables().next_rows

    def _require_tables(self) -> core.MazeTables:
        if self._tables is None:
            raise EpisodeFinished(f"{type(self).__name__}: no episode yet; call reset() first.")
        return self._tables

    # --- Env API ---
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        if self.plan_step_limit is not None:
            check_plan_time_limit(self, self.plan_step_limit)
        if options:
            raise InvalidEnvArgument(
                f"{type(self).__name__}.reset: unknown option(s) {sorted(options)}; this env takes no reset options."
            )
        start = core.start_episode(self.np_random, self.params, seed)
        self._tables = start.tables
        self._rows = start.tables.next_rows
        self._views = start.tables.view_list
        if self.obs_format != "image":  # per-cell views converted once a reset; steps stay one lookup
            self._views = [format_views(view, self.obs_format) for view in self._views]
        self._draw = start.draw
        self._cell, self._goal, self._map_index = start.cell, start.goal, start.map_index
        self._goal_view = self._views[start.goal]
        self._t = 0
        self._done = False
        info: dict[str, Any] = {"distance": self._l1[self._goal][self._cell]}
        if not self._explore:
            info["context"] = format_context(core.make_context(start), self.obs_format)
        if self._expose_state:
            info["state"] = core.hidden_state(self._tables, self._cell, self._goal, self._map_index)
        if self._window is not None:
            self._show()
        return {"view": self._views[self._cell].copy(), "goal": self._goal_view.copy()}, info

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        # Fast path for a plain int; everything else (numpy ints, 0-d arrays, bad input) is checked.
        if action.__class__ is not int or not 0 <= action < 4:
            action = self._check_action(action)
        if self._done:
            when = (
                "before the first reset"
                if self._tables is None
                else "after the episode ended (terminated or truncated)"
            )
            raise EpisodeFinished(f"{type(self).__name__}.step called {when}; call reset() to start a new episode.")
        cell, goal = self._cell, self._goal
        t = self._t = self._t + 1
        if self._explore:
            # core.explore_step, inlined: a function call is a sizeable share of so short a step.
            nxt = self._rows[cell][action]
            if nxt == goal:
                reward = 1.0
                goal = self._goal = self._draw(nxt)
                self._goal_view = self._views[goal]
            else:
                reward = 0.0
            terminated = False
            truncated = self._done = t >= self._limit
            distance = self._l1[goal][nxt]
        else:
            nxt = self._rows[cell][action]
            distance = self._l1[goal][nxt]
            reward, terminated, truncated = core.plan_outcome(
                nxt == goal, nxt == cell, t >= self._limit, distance, self.params.size
            )
            self._done = terminated or truncated
        self._cell = nxt
        info: dict[str, Any] = {"distance": distance}
        if self._expose_state:
            assert self._tables is not None  # a reset made them
            info["state"] = core.hidden_state(self._tables, nxt, goal, self._map_index)
        if self._window is not None:
            self._show()
        return {"view": self._views[nxt].copy(), "goal": self._goal_view.copy()}, reward, terminated, truncated, info

    def _check_action(self, action: Any) -> int:
        value = action
        if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "iu":
            value = value.item()
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or not 0 <= value < 4:
            raise InvalidAction(
                f"{type(self).__name__}: action={action!r} is invalid; expected an int in "
                "[0, 4): 0 up, 1 down, 2 left, 3 right."
            )
        return int(value)

    @property
    def plan_step_limit(self) -> int | None:
        """The most steps a plan-mode episode lasts after reset (the horizon); None in explore mode."""
        return None if self._explore else self.params.horizon

    def get_keys_to_action(self) -> dict[tuple[str, ...], int]:
        """w/s/a/d for `gymnasium.utils.play`; play with `wait_on_player=True`, the maze has no no-op."""
        return {("w",): 0, ("s",): 1, ("a",): 2, ("d",): 3}

    def render(self) -> np.ndarray | str | None:
        """The map as an RGB frame ("rgb_array") or text ("ansi"); in "human" mode it redraws the window
        (reset and step already do) and returns None."""
        if self.render_mode is None:
            gym.logger.warn(
                f"{type(self).__name__}.render called without a render_mode; pass render_mode="
                f"'rgb_array', 'ansi' or 'human' to the constructor."
            )
            return None
        layout = self.layout
        if self.render_mode == "ansi":
            return render_ansi(layout, self.agent_position, self.goal_position)
        if self.render_mode == "human":
            self._show()
            return None
        return self._frame()

    def _frame(self) -> np.ndarray:
        return render_rgb(self.layout, self.agent_position, self.goal_position, self.params.view_size)

    def _show(self) -> None:
        assert self._window is not None  # only called in human mode, which opens it
        caption = self.spec.id if self.spec is not None else type(self).__name__
        self._window.show(self._frame(), f"{caption}  step {self._t}")

    def close(self) -> None:
        """Close the human-mode window, if one is open (the env itself holds nothing else to free)."""
        if self._window is not None:
            self._window.close()
