"""BlindColorMatching: a blind KUKA iiwa sorts three cubes onto the floor tiles of their colours."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from pomdp_plan_bench.contract import Context, check_mode
from pomdp_plan_bench.envs.action_checks import RealAction
from pomdp_plan_bench.envs.bcm import observation as obsmod
from pomdp_plan_bench.envs.bcm import scene as scenemod
from pomdp_plan_bench.envs.bcm.configurations import N_SPOTS, Configuration, enumerate_configurations, split_indices
from pomdp_plan_bench.envs.bcm.kinematics import JOINT_LIMITS, SPOT_XY
from pomdp_plan_bench.envs.bcm.scene import (
    CONTROL_HZ,
    PLACED_HEIGHT,
    PLACED_SPEED,
    SENSE_RADIUS,
    TILE_HALF,
    Checkpoint,
    Layout,
    Scene,
    Snapshot,
)
from pomdp_plan_bench.envs.limits import check_plan_time_limit
from pomdp_plan_bench.envs.window import HumanWindow
from pomdp_plan_bench.errors import EnvClosed, EpisodeFinished, InvalidEnvArgument, reject_unknown_kwargs

OBSERVATIONS: tuple[str, ...] = ("pomdp", "mdp")
_ACTION = RealAction(
    env="BlindColorMatching",
    shape=(8,),
    dtype=np.float64,
    low=-1.0,
    high=1.0,
    expected="a float array of shape (8,): 7 joint targets as fractions of the joint limits, then the suction signal",
    hint="clip it, e.g. np.clip(a, -1, 1) (joint targets are normalised by the joint limits)",
)
_JOINT_LIMITS = JOINT_LIMITS.tolist()  # (7,) as Python floats
_PLACED_SPEED2 = PLACED_SPEED**2  # compared with a cube's squared speed
DEFAULT_HORIZON = 192  # the paper's planning length (appendix D)
DEFAULT_MAX_STEPS = 3000
CHECKPOINT_EVERY = 256
CHECKPOINT_MIN_HELD_HEIGHT = 0.06  # m, a held cube's centre (3.5 cm clear of the floor)
_CACHE_SIZE = 8  # expert runs kept per env (~0.3 MB each), so repeated resets with one seed skip the expert


class BlindColorMatchingEnv(gym.Env):
    """
    ## Description

    The paper's Blind Color Matching task (section 5.1, appendix D), in PyBullet (DIRECT mode, one
    ``BulletClient`` per env). A KUKA iiwa stands at the centre of six spots on a hexagon (0.6 m
    from its axis, spot ``s`` at azimuth 30 + 60 s degrees, spots ``s`` and ``s +- 1`` neighbours).
    Three spots hold 5 cm cubes, three hold 14 cm floor tiles; cubes and tiles are red, green and
    blue. A cube never stands on a spot adjacent to the tile of its own colour, which leaves 192
    configurations (``configurations.enumerate_configurations``). The robot must put every cube on
    the tile of its colour with a suction grasp, but it is blind: it senses a cube's or a floor's
    colour only when its tip is within ``SENSE_RADIUS`` = 0.10 m of the cube's centre or of the
    spot's floor centre; otherwise it perceives only its own body. It has to explore, remember and
    infer (the adjacency rule lets it skip spots), then pick and place.

    ## Action Space

    ``Box(-1, 1, (8,))`` float32:

    | index | meaning |
    |-------|---------|
    | 0..6  | absolute position target of joint j as a fraction of its limit: ``q_target[j] = action[j] * limit[j]`` (limits +-170, +-120, +-170, +-120, +-170, +-120, +-175 degrees), tracked by PyBullet position control (gain 0.3, 300 N m) |
    | 7     | suction: > 0 grasp / keep holding, <= 0 release |

    The grasp is a fixed constraint made only when the signal is on, nothing is held and link 7
    is within 0.01 m of a cube (closest points); it keeps the cube's pose relative to link 7.
    An action of the wrong shape or dtype (strings, bools, complex), with NaN or outside [-1, 1]
    raises ``InvalidAction``.

    ## Observation Space

    ``observation="pomdp"`` (default): ``Box(22,)`` float32, the paper's blind observation: joint
    positions (7), holding flag (1), the sensed cube's position (3), quaternion (4) and colour
    one-hot (3) or ten zeros, the sensed floor one-hot over (red, green, blue, bare spot) or four
    zeros. ``observation="mdp"``: ``Box(43,)`` float32, appendix D's full state (joint positions 7,
    held-cube one-hot 3, tip position 3, per cube position 3 + quaternion 4 + colour index 1, per
    spot tile colour index or -1). Layouts and bounds: ``pomdp_plan_bench.envs.bcm.observation``.

    ## Rewards

    Sparse: 1.0 on the step at which all three cubes rest on the tiles of their colours (centre
    inside the tile's square, at most 1 cm above resting height, slower than 5 cm/s, not held),
    else 0.0. ``info["placed"]`` counts the cubes resting on their tiles now (partial credit).

    ## Starting State

    ``reset(seed=s)`` takes configuration ``s % n`` of the split (``n`` = 160 train, 32 test, 192
    all; a seedless reset draws one from the env's generator) and moves each cube by U(-2, 2) cm in
    x and y and U(-30, 30) degrees in yaw, from the seed. The robot starts at rest, tip 0.35 m up
    and 0.45 m out at azimuth 0, nothing held. ``mode="explore"`` returns that first observation.
    ``mode="plan"`` (the task) runs the scripted expert (``BcmExpert``) to completion to learn the
    episode's length T, brings the scene back to step ``L = T - horizon`` of that run (PyBullet
    restoreState of a checkpoint, then a replay of a few hundred steps; bit-exact, checked) and
    returns the observation there; ``info["context"]`` is a ``Context`` with ``observations`` (L, 22) and
    ``actions`` (L, 8) (``(L, 43)`` observations in MDP mode); ``info["expert_steps"]`` (T),
    ``info["expert_solved"]`` and ``info["expert_seed"]`` describe that expert run, and
    ``expert_actions()`` returns its (T, 8) actions (for oracles). A run is cached per env (8
    runs), so a second reset with the same seed only restores. The expert solves all 192
    configurations (tested), in 1,500..2,700 steps (about 2,000 on average).

    Every ``info`` has ``placed`` (cubes on their tiles now) and ``step`` (steps since the start
    of the episode, context included).

    ## Episode End

    Terminated when all three cubes are placed. Truncated after ``max_episode_steps`` (3,000)
    steps in explore mode, after ``horizon`` (192) agent steps in plan mode. A ``step`` after the
    end raises ``EpisodeFinished``.

    ## Arguments

    * ``mode``: ``"plan"`` (default) or ``"explore"``.
    * ``observation``: ``"pomdp"`` (default, 22) or ``"mdp"`` (43).
    * ``split``: ``"train"`` (default, 160 configurations), ``"test"`` (32, never in train) or ``"all"``.
    * ``horizon``: steps left to the agent in plan mode (default 192), 1 .. max_episode_steps - 1.
    * ``max_episode_steps``: explore-mode episode limit (default 3,000); also the expert's budget.
    * ``render_mode``: ``None``, ``"rgb_array"`` (128 x 128 TinyRenderer image, no GPU or display) or
      ``"human"``: that image, scaled to 640 x 640, in a pygame window after every reset and step (at
      most ``metadata["render_fps"]`` = 60 a second, the control rate; TinyRenderer takes tens of ms a
      frame, so usually slower). Needs pygame: ``pip install ".[human]"`` in a clone, or ``pip install pygame``.
    * ``expose_state``: put the hidden state in ``info["state"]`` (configuration index, cube and
      tile colours, spots and positions, held cube, tip).

    Physics: 60 Hz control, 4 substeps at 240 Hz. Runs are bit-identical across fresh clients,
    soft resets and processes. Every 1,000 resets the env makes a new PyBullet client (~30 ms), since
    Bullet keeps a record of every body it made until its client goes: this bounds the memory.

    ``pickle`` and ``copy.deepcopy`` work at any point of an episode: the copy makes its own client,
    redoes the last reset from the same generator state and replays the episode's actions, so it is
    bit for bit the original (a plan-mode copy reruns the expert once: seconds). After ``close()``,
    ``reset``, ``step`` and ``render`` raise ``EnvClosed``; ``render`` before the first reset raises
    ``EpisodeFinished``.

    ## Registered Configurations

    * ``BlindColorMatching-v0``: the task (blind 22-dim observation).
    * ``BlindColorMatching-MDP-v0``: ``observation="mdp"``.

    ## Version History

    * v0: first version.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": CONTROL_HZ}
    expert_entry_point = "pomdp_plan_bench.experts.bcm_expert:BcmExpert"

    def __init__(
        self,
        mode: str = "plan",
        observation: str = "pomdp",
        split: str = "train",
        horizon: int = DEFAULT_HORIZON,
        max_episode_steps: int = DEFAULT_MAX_STEPS,
        render_mode: str | None = None,
        expose_state: bool = False,
        **unknown: Any,
    ) -> None:
        name = type(self).__name__
        reject_unknown_kwargs(name, unknown)
        # What a copy is remade from (__getstate__): the kwargs, then the last reset and its actions.
        self._kwargs = {
            "mode": mode,
            "observation": observation,
            "split": split,
            "horizon": horizon,
            "max_episode_steps": max_episode_steps,
            "render_mode": render_mode,
            "expose_state": expose_state,
        }
        self._episode_rng: Mapping[str, Any] | None = None  # np_random's state at the start of the last reset
        self._episode_seed: int | None = None
        self._episode_actions: list[np.ndarray] = []
        self.mode = check_mode(name, mode)
        if observation not in OBSERVATIONS:
            raise InvalidEnvArgument(
                f"{name}: observation={observation!r} is not one of {OBSERVATIONS}; use 'pomdp' (the blind 22-dim task observation) or 'mdp' (the 43-dim full state)."
            )
        self.observation = observation
        self.split = split
        self._indices = split_indices(split)
        if (
            not isinstance(max_episode_steps, (int, np.integer))
            or isinstance(max_episode_steps, bool)
            or max_episode_steps < 2
        ):
            raise InvalidEnvArgument(
                f"{name}: max_episode_steps={max_episode_steps!r} must be an int >= 2 (default {DEFAULT_MAX_STEPS})."
            )
        self.max_episode_steps = int(max_episode_steps)
        if (
            not isinstance(horizon, (int, np.integer))
            or isinstance(horizon, bool)
            or not 1 <= horizon < self.max_episode_steps
        ):
            raise InvalidEnvArgument(
                f"{name}: horizon={horizon!r} must be an int in 1..{self.max_episode_steps - 1} (default {DEFAULT_HORIZON}, the paper's plan length)."
            )
        self.horizon = int(horizon)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise InvalidEnvArgument(
                f"{name}: render_mode={render_mode!r} is not supported; use None, 'rgb_array' or 'human'."
            )
        self.render_mode = render_mode
        self._window = HumanWindow(name, self.metadata["render_fps"]) if render_mode == "human" else None
        if not isinstance(expose_state, bool):
            raise InvalidEnvArgument(f"{name}: expose_state={expose_state!r} must be True or False.")
        self.expose_state = expose_state

        self._blind_low, self._blind_high = obsmod.blind_bounds()
        self._full_low, self._full_high = obsmod.full_bounds()
        low, high = (self._blind_low, self._blind_high) if observation == "pomdp" else (self._full_low, self._full_high)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(8,), dtype=np.float32)

        self._scene = Scene()
        self._layout: Layout | None = None
        self._config_index = -1
        self._spot_tile_color = np.full(N_SPOTS, -1.0)
        self._target_xy = np.zeros((3, 2))
        self._target_xy_list = [(0.0, 0.0)] * 3
        self._snap: Snapshot | None = None
        self._blind = np.zeros(obsmod.BLIND_DIM, dtype=np.float32)
        self._obs = np.zeros(self.observation_space.shape, dtype=np.float32)
        self._placed = 0
        self._t = 0
        self._limit = self.max_episode_steps
        self._finished = True
        self._expert_runs: OrderedDict[tuple, ExpertRun] = OrderedDict()
        self._run: ExpertRun | None = None

    # --- gymnasium API ----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        self._require_scene("reset")
        super().reset(seed=seed)
        if self.plan_step_limit is not None:
            check_plan_time_limit(self, self.plan_step_limit)
        if self._scene.layouts_set >= scenemod.SCENE_RENEW_LAYOUTS:
            self._renew_scene()
        self._episode_rng = self.np_random.bit_generator.state
        self._episode_seed = seed
        self._episode_actions = []
        result = self._begin(seed)
        if self._window is not None:
            self._show()
        return result

    def _begin(self, seed: int | None) -> tuple[np.ndarray, dict]:
        """The body of reset after seeding: draw the episode from np_random, set the scene up."""
        n = len(self._indices)
        k = seed % n if seed is not None else int(self.np_random.integers(n))
        self._config_index = self._indices[k]
        config = enumerate_configurations()[self._config_index]
        layout = Layout.sample(config, self.np_random)
        expert_seed = int(self.np_random.integers(2**31))  # drawn in both modes, so layouts agree
        info: dict[str, Any] = {}
        if self.mode == "explore":
            self._start(layout)
            self._limit = self.max_episode_steps
        else:
            run = self._expert_run(layout, expert_seed)
            self._run = run
            length = run.start
            self._start(layout)  # the cubes of this layout (their colours are not in a saved state)
            self._scene.restore(run.checkpoint)
            self._replay(run.actions[run.checkpoint_step : length])
            if not self._reproduces(run):
                # A checkpoint is taken only where it restores exactly (tested); should one not,
                # the whole replay from the start still is.
                self._start(layout)
                self._replay(run.actions[:length])
                if not self._reproduces(run):
                    raise RuntimeError(
                        "BlindColorMatching: replaying the expert did not reproduce its run; the physics is not deterministic here."
                    )
            self._t = length
            self._limit = length + self.horizon
            info["context"] = Context(
                observations=run.observations[:length].copy(), actions=run.actions[:length].copy()
            )
            info["expert_steps"] = len(run.actions)
            info["expert_solved"] = run.solved
            info["expert_seed"] = expert_seed
        self._finished = False
        info.update(self._info())
        return self._obs.copy(), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._finished:
            self._require_scene("step")
            when = "before the first reset" if self._layout is None else "after the episode ended"
            raise EpisodeFinished(f"BlindColorMatching: step() {when}; call reset() first.")
        a = _ACTION.array(action)
        self._episode_actions.append(a)
        self._control(a)
        self._t += 1
        self._observe()
        terminated = self._placed == 3
        truncated = not terminated and self._t >= self._limit
        self._finished = terminated or truncated
        if self._window is not None:
            self._show()
        return self._obs.copy(), (1.0 if terminated else 0.0), terminated, truncated, self._info()

    @property
    def plan_step_limit(self) -> int | None:
        """The most steps a plan-mode episode lasts after reset (the horizon); None in explore mode."""
        return self.horizon if self.mode == "plan" else None

    def render(self) -> np.ndarray | None:
        """The camera image ("rgb_array"); in "human" mode it redraws the window (reset and step
        already do) and returns None."""
        if self.render_mode is None:
            return None
        self._require_scene("render")
        if self._layout is None:
            raise EpisodeFinished("BlindColorMatching: render() before the first reset; call reset() first.")
        if self.render_mode == "human":
            self._show()
            return None
        return self._scene.render()

    def _show(self) -> None:
        assert self._window is not None  # only called in human mode, which opens it
        caption = self.spec.id if self.spec is not None else type(self).__name__
        self._window.show(self._scene.render(), f"{caption}  step {self._t}  placed {self._placed}/3")

    def close(self) -> None:
        scene = getattr(self, "_scene", None)
        if scene is not None:
            scene.close()
        self._scene = None  # type: ignore[assignment]
        self._finished = True
        window = getattr(self, "_window", None)
        if window is not None:
            window.close()

    def __del__(self) -> None:
        self.close()

    def __getstate__(self) -> dict:
        """What a copy is remade from: the kwargs, the last reset's seed and generator state, its actions.

        The PyBullet client itself cannot be copied; the physics is deterministic, so a new scene
        that replays the episode is bit for bit the same (``pickle`` and ``copy.deepcopy`` both use this).
        """
        return {
            "kwargs": dict(self._kwargs),
            "spec": self.spec,
            "closed": self._scene is None,
            "np_random_seed": getattr(self, "_np_random_seed", None),
            "episode_rng": self._episode_rng,
            "episode_seed": self._episode_seed,
            "episode_actions": [a.copy() for a in self._episode_actions],
        }

    def __setstate__(self, state: dict) -> None:
        type(self).__init__(self, **state["kwargs"])
        self.spec = state["spec"]
        window, self._window = self._window, None  # a human-mode copy replays its episode undrawn
        if state["episode_rng"] is not None:
            rng_state = state["episode_rng"]
            self._np_random = np.random.Generator(getattr(np.random, rng_state["bit_generator"])())
            self._np_random.bit_generator.state = rng_state
            self._np_random_seed = state["np_random_seed"]
            self._episode_rng, self._episode_seed = rng_state, state["episode_seed"]
            self._begin(state["episode_seed"])
            for a in state["episode_actions"]:
                self.step(a)
        self._window = window
        if state["closed"]:
            self.close()

    def _require_scene(self, what: str) -> None:
        if getattr(self, "_scene", None) is None:
            raise EnvClosed(
                f"BlindColorMatching: {what}() after close(); the PyBullet client is gone. "
                "Make a new env (gymnasium.make) instead."
            )

    def _renew_scene(self) -> None:
        """A new PyBullet client for the old one (bounds Bullet's per-body memory; runs stay bit-identical)."""
        self._scene.close()
        self._scene = Scene()
        self._expert_runs.clear()  # their checkpoints lived in the old client
        self._run = None

    def expert_actions(self) -> np.ndarray:
        """(T, 8) float32: the whole expert run behind this plan-mode episode (the context's actions,
        then the ``horizon`` the expert itself took); for oracles and debugging."""
        if self.mode != "plan" or self._run is None:
            raise InvalidEnvArgument(
                "BlindColorMatching: expert_actions() exists after a reset in mode='plan' only; "
                "in mode='explore' run pomdp_plan_bench.experts.make_expert(env) yourself."
            )
        return self._run.actions.copy()

    # --- what the expert may read ------------------------------------------------------------------
    def blind_observation(self) -> np.ndarray:
        """(22,) the blind observation of the current step, whatever `observation` the env returns."""
        return self._blind.copy()

    @property
    def configuration(self) -> Configuration:
        """The current episode's configuration (hidden state)."""
        return enumerate_configurations()[self._config_index]

    # --- internals ---------------------------------------------------------------------------------
    def _start(self, layout: Layout) -> None:
        self._layout = layout
        config = layout.config
        self._spot_tile_color = np.full(N_SPOTS, -1.0)
        for spot, color in zip(config.tile_spots, config.tile_colors):
            self._spot_tile_color[spot] = color
        self._target_xy = SPOT_XY[list(config.targets)]  # (3, 2) centre of cube i's tile
        self._target_xy_list = [(x, y) for x, y in self._target_xy.tolist()]
        self._scene.set_layout(layout)
        self._t = 0
        self._observe()

    def _replay(self, actions: np.ndarray) -> None:
        for a in actions:
            self._control(a)
        self._observe()

    def _reproduces(self, run: ExpertRun) -> bool:
        assert self._snap is not None  # set by every _observe
        return np.array_equal(self._obs, run.observations[run.start]) and _same_snapshot(self._snap, run.snapshot)

    def _control(self, a: np.ndarray) -> None:
        # the joint targets a[:7] * JOINT_LIMITS in float64, as Python floats (what PyBullet takes)
        values = a.tolist()
        self._scene.control([v * limit for v, limit in zip(values, _JOINT_LIMITS)], values[7] > 0.0)

    def _observe(self) -> None:
        snap = self._scene.snapshot()
        self._snap = snap
        assert self._layout is not None  # a scene is observed only once a layout is set
        colors = self._layout.config.cube_colors
        self._blind = obsmod.blind_observation(
            snap.q,
            snap.attached,
            snap.tip,
            snap.cube_pos,
            snap.cube_quat,
            colors,
            self._spot_tile_color,
            SENSE_RADIUS,
            self._blind_low,
            self._blind_high,
        )
        if self.observation == "pomdp":
            self._obs = self._blind
        else:
            self._obs = obsmod.full_state(
                snap.q,
                snap.attached,
                snap.tip,
                snap.cube_pos,
                snap.cube_quat,
                colors,
                self._spot_tile_color,
                self._full_low,
                self._full_high,
            )
        self._placed = self._count_placed(snap)

    def _count_placed(self, snap: Snapshot) -> int:
        """The cubes resting on their tiles: within the tile, low enough, slower than PLACED_SPEED.

        Scalar arithmetic on 3 cubes (numpy costs more than the test on arrays this small); the
        speed test is decided by `np.einsum`, as it always was, only within a rounding band of the
        threshold, where a differently ordered sum could round to the other side.
        """
        placed = 0
        targets = self._target_xy_list
        for i, ((x, y, z), (vx, vy, vz)) in enumerate(zip(snap.cube_pos.tolist(), snap.cube_vel.tolist())):
            tx, ty = targets[i]
            if i == snap.attached or not (abs(x - tx) < TILE_HALF and abs(y - ty) < TILE_HALF and z <= PLACED_HEIGHT):
                continue
            speed2 = vx * vx + vy * vy + vz * vz
            if abs(speed2 - _PLACED_SPEED2) <= 1e-12 * _PLACED_SPEED2:
                speed2 = float(np.einsum("i,i->", snap.cube_vel[i], snap.cube_vel[i]))
            placed += speed2 < _PLACED_SPEED2
        return placed

    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = {"placed": self._placed, "step": self._t}
        if self.expose_state:
            info["state"] = self._state()
        return info

    def _state(self) -> dict[str, Any]:
        assert self._layout is not None and self._snap is not None  # called after a reset
        config = self._layout.config
        snap = self._snap
        return {
            "configuration": int(self._config_index),
            "cube_colors": np.array(config.cube_colors, dtype=np.int64),
            "cube_spots": np.array(config.cube_spots, dtype=np.int64),
            "tile_colors": np.array(config.tile_colors, dtype=np.int64),
            "tile_spots": np.array(config.tile_spots, dtype=np.int64),
            "tile_pos": np.array([[*SPOT_XY[s], 0.0] for s in config.tile_spots]),
            "cube_pos": snap.cube_pos.copy(),
            "cube_quat": snap.cube_quat.copy(),
            "held": int(snap.attached),
            "tip": snap.tip.copy(),
        }

    def _expert_run(self, layout: Layout, expert_seed: int) -> ExpertRun:
        """The expert's whole episode from `layout`, with the last checkpoint at or before T - horizon."""
        key = (self._config_index, layout.cube_xy.tobytes(), layout.cube_yaw.tobytes(), expert_seed)
        if key in self._expert_runs:
            self._expert_runs.move_to_end(key)
            return self._expert_runs[key]
        from pomdp_plan_bench.experts.bcm_expert import BcmExpert  # the expert imports this module

        self._start(layout)
        expert = BcmExpert()
        expert.reset(self, seed=expert_seed)
        observations = [self._obs]
        assert self._snap is not None
        snapshots: list[Snapshot] = [self._snap]
        actions = []
        # saveState serialises the world, so it costs many steps: a checkpoint about every
        # CHECKPOINT_EVERY steps, and at reset a short replay from the last one before T - horizon.
        # Not while a held cube is still near the floor: restoring such a state can differ from the
        # run in the last bits (Bullet's contact caches), which the check at reset catches.
        checkpoints: list[tuple[int, Checkpoint]] = []
        due = 0
        solved = False
        for t in range(self.max_episode_steps):
            snap = self._snap
            assert snap is not None
            held = snap.attached
            if t >= due and (held < 0 or snap.cube_pos[held, 2] > CHECKPOINT_MIN_HELD_HEIGHT):
                checkpoints.append((t, self._scene.checkpoint()))
                due = t + CHECKPOINT_EVERY
            a = expert.act(self._obs, {})
            actions.append(a)
            self._control(_ACTION.array(a))
            self._observe()
            observations.append(self._obs)
            assert self._snap is not None
            snapshots.append(self._snap)
            if self._placed == 3:
                solved = True
                break
        start = max(len(actions) - self.horizon, 0)
        keep = max(k for k, (t, _) in enumerate(checkpoints) if t <= start)
        for k, (_, cp) in enumerate(checkpoints):
            if k != keep:
                self._scene.discard(cp)
        checkpoint_step, checkpoint = checkpoints[keep]
        run = ExpertRun(
            np.stack(observations),
            np.stack(actions).astype(np.float32),
            solved,
            start,
            checkpoint_step,
            checkpoint,
            snapshots[start],
        )
        self._expert_runs[key] = run
        if len(self._expert_runs) > _CACHE_SIZE:
            self._scene.discard(self._expert_runs.popitem(last=False)[1].checkpoint)
        return run


@dataclass(frozen=True)
class ExpertRun:
    """One whole expert episode and a checkpoint of the scene where the agent takes over."""

    observations: np.ndarray  # (T + 1, D)
    actions: np.ndarray  # (T, 8) float32
    solved: bool
    start: int  # L = max(T - horizon, 0)
    checkpoint_step: int  # <= L
    checkpoint: Checkpoint  # the scene at checkpoint_step
    snapshot: Snapshot  # what the scene read at step L, to check the restore against


def _same_snapshot(a: Snapshot, b: Snapshot) -> bool:
    return (
        a.attached == b.attached
        and np.array_equal(a.q, b.q)
        and np.array_equal(a.tip, b.tip)
        and np.array_equal(a.cube_pos, b.cube_pos)
        and np.array_equal(a.cube_quat, b.cube_quat)
        and np.array_equal(a.cube_vel, b.cube_vel)
    )
