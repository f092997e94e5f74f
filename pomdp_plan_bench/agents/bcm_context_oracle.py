"""The BlindColorMatching context-oracle: a perfect memory of the context plus known robot dynamics.

It reads only what the protocol hands an agent (the Context and the current observation) and
plans the remaining ``horizon`` actions in three steps:

1. **Knowledge.** :func:`reconstruct` reads off the context what it revealed: each spot whose
   floor was sensed (its tile colour, or "bare" with the colour of the cube on it; the spot is the
   one joint 1 points at, as the tool points down), the configurations consistent with that (the
   adjacency rule prunes them, ``configurations.consistent_indices``), where each sensed cube
   first rested (position and yaw), and from the current observation the joint positions and
   whether a cube is held. In MDP mode the observation is the full state, so everything is known.
2. **The expert's mind.** The context's actions are the expert's, and the expert decides from the
   blind observation alone, so feeding it the context observations one by one rebuilds its
   belief and its place in its script exactly. Its only free choices are seeded draws (which spot
   to explore next, ties between orders of the moves); they are recovered by a depth-first search
   over the options, a branch surviving only while every action it makes equals the context's
   (``BcmExpert.reset(..., rng=)`` takes the scripted draws).
3. **Motion.** A private PyBullet scene with the reconstructed layout replays the context's
   actions from the start (the robot starts at rest at its home pose; the physics is
   deterministic), which yields the joint velocities and the pose of a held cube that one
   observation does not show; the rebuilt expert then carries on in that scene for ``horizon``
   steps, and its actions are the plan.

Gaps (what the context does not reveal, so no open-loop planner can know): a cube never sensed in
the context is put at the nominal centre of its spot with yaw 0 (the true one is up to 2 cm off
in x and y and 30 degrees in yaw, which the plan cannot correct, as the expert would after
sensing it), and the colours of cubes and tiles never sensed are those of the first consistent
configuration (they change nothing the expert does once the moves are settled, but a context that
ends before they are settled makes the plan a guess among the consistent ones). The first sensed
position of a cube is used as its starting one, though resting cubes drift by up to ~0.3 mm before
they are sensed, so the private scene tracks the real one to ~1e-3 (max over the observation),
not bit for bit. Where the expert's run cannot be rebuilt (no branch reproduces the context) the
plan holds the current joint positions and suction; :attr:`BCMContextOracle.last_rebuilt` says
which happened.

Measured on the test split (seed i = episode i): with the registered horizon 192 every context
settles the moves and has sensed every cube, and all 32 episodes are solved (blind and MDP);
with ``horizon=700`` 12 of 12, with ``horizon=1300`` (the context ends during exploration) 8 of 12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.envs.bcm import observation as obsmod
from pomdp_plan_bench.envs.bcm.configurations import (
    N_SPOTS,
    Configuration,
    consistent_indices,
    determined_moves,
    enumerate_configurations,
)
from pomdp_plan_bench.envs.bcm.kinematics import JOINT_LIMITS, SPOT_AZIMUTHS, SPOT_XY
from pomdp_plan_bench.envs.bcm.scene import CUBE_HALF, SENSE_RADIUS, Layout, Scene
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.experts.bcm_expert import BcmExpert
from pomdp_plan_bench.scoring.protocol import Plan, TaskSpec

RESTING_Z = CUBE_HALF + 0.003  # m; a sensed cube centre this low rests on the floor
SPOT_MATCH = 0.035  # m; a resting cube this close to a spot centre stands on it (the jitter is <= 2.8 cm)
MAX_REPLAYS = 400  # depth-first branches tried before giving up on rebuilding the expert's run


@dataclass(frozen=True)
class BcmKnowledge:
    """What the context revealed about the episode."""

    facts: dict[int, int]  # spot -> content sensed there (cube colour c, or 3 + tile colour c)
    candidates: np.ndarray  # indices of the configurations consistent with `facts`
    cube_xy: dict[int, np.ndarray]  # spot -> (2,) where the cube on it was first sensed at rest
    cube_yaw: dict[int, float]  # spot -> yaw of that cube (rad)
    q: np.ndarray  # (7,) joint positions now
    holding: bool  # a cube is held now

    @property
    def moves(self) -> tuple[tuple[int, int], ...] | None:
        """The (cube spot, tile spot) moves if the knowledge settles them, else None."""
        return determined_moves(self.candidates)

    def layout(self, config: Configuration) -> Layout:
        """`config` with each cube where it was sensed, or at its spot's nominal centre (yaw 0) if never."""
        xy = np.array([self.cube_xy.get(s, SPOT_XY[s]) for s in config.cube_spots], dtype=np.float64)
        yaw = np.array([self.cube_yaw.get(s, 0.0) for s in config.cube_spots], dtype=np.float64)
        return Layout(config, xy, yaw)


def _yaw(quat: np.ndarray) -> float:
    x, y, z, w = (float(v) for v in quat)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _pointed_spot(q: np.ndarray) -> int:
    """The spot joint 1 points at (with the tool down, the tip's azimuth is q1)."""
    diff = np.angle(np.exp(1j * (SPOT_AZIMUTHS - float(q[0]))))
    return int(np.argmin(np.abs(diff)))


def blind_from_full(full: np.ndarray) -> np.ndarray:
    """(N, 22) blind observations rebuilt from (N, 43) full states (what the expert would have sensed)."""
    low, high = obsmod.blind_bounds()
    out = np.empty((len(full), obsmod.BLIND_DIM), dtype=np.float32)
    for k, f in enumerate(np.asarray(full, dtype=np.float64)):
        held = int(np.argmax(f[7:10])) if f[7:10].max() > 0.5 else -1
        cubes = f[13:37].reshape(3, 8)
        colors = tuple(int(np.rint(c)) for c in cubes[:, 7])
        out[k] = obsmod.blind_observation(
            f[0:7], held, f[10:13], cubes[:, 0:3], cubes[:, 3:7], colors, np.round(f[37:43]), SENSE_RADIUS, low, high
        )
    return out


def reconstruct(observations: np.ndarray, current: np.ndarray) -> BcmKnowledge:
    """The knowledge in context `observations` ((L, 22) blind or (L, 43) full) and the `current` one."""
    obs = np.asarray(observations, dtype=np.float64)
    now = np.asarray(current, dtype=np.float64)
    facts: dict[int, int] = {}
    cube_xy: dict[int, np.ndarray] = {}
    cube_yaw: dict[int, float] = {}
    if now.shape[-1] == obsmod.FULL_DIM:
        # The full state shows every spot's tile and every cube: read them off the first observation
        # (before anything moved).
        first = obs[0] if len(obs) else now
        for spot in range(N_SPOTS):
            if first[37 + spot] >= 0:
                facts[spot] = 3 + int(np.rint(first[37 + spot]))
        for cube in first[13:37].reshape(3, 8):
            spot = int(np.argmin(np.linalg.norm(SPOT_XY - cube[:2], axis=1)))
            facts[spot] = int(np.rint(cube[7]))
            cube_xy[spot], cube_yaw[spot] = cube[:2].copy(), _yaw(cube[3:7])
        holding = bool(now[7:10].max() > 0.5)
    else:
        for o in obs:
            floor, color = o[obsmod.FLOOR], o[obsmod.CUBE_COLOR]
            pos = o[obsmod.CUBE_POS]
            if color.any() and o[obsmod.HELD] < 0.5 and pos[2] < RESTING_Z:
                d = np.linalg.norm(SPOT_XY - pos[:2], axis=1)
                spot = int(np.argmin(d))
                if d[spot] < SPOT_MATCH and spot not in cube_xy:
                    cube_xy[spot], cube_yaw[spot] = pos[:2].copy(), _yaw(o[obsmod.CUBE_QUAT])
            if not floor.any():
                continue
            spot, sensed = _pointed_spot(o[obsmod.Q]), int(np.argmax(floor))
            if sensed in (0, 1, 2):
                facts.setdefault(spot, 3 + sensed)
            elif color.any() and spot not in facts:  # a bare spot shows the colour of the cube still on it
                facts[spot] = int(np.argmax(color))
        holding = bool(now[obsmod.HELD] > 0.5)
        for spot in [s for s in cube_xy if facts.get(s, -1) >= 3]:  # a cube seen after it was placed on a tile
            del cube_xy[spot], cube_yaw[spot]
    candidates = consistent_indices(facts)
    if len(candidates) == 0:  # a misread fact; keep what the tiles alone say
        candidates = consistent_indices({s: c for s, c in facts.items() if c >= 3})
    return BcmKnowledge(facts, candidates, cube_xy, cube_yaw, now[0:7].copy(), holding)


# --- rebuilding the expert's run -------------------------------------------------------------------
class _NeedChoice(Exception):
    def __init__(self, n: int) -> None:
        super().__init__(n)
        self.n = n


class _ScriptedDraws:
    """Stands in for the expert's generator: repeats `picks`, then asks for the next one (or, once
    the context is rebuilt, draws from `free`)."""

    def __init__(self, picks: list[int]) -> None:
        self.picks = picks
        self.used = 0
        self.free: np.random.Generator | None = None

    def _next(self, n: int) -> int:
        if self.used < len(self.picks):
            self.used += 1
            return self.picks[self.used - 1]
        raise _NeedChoice(n)

    def choice(self, n: int, p: np.ndarray | None = None) -> int:
        if self.free is not None and self.used >= len(self.picks):
            return int(self.free.choice(n, p=p))
        return self._next(int(n))

    def shuffle(self, items: list) -> None:
        if self.free is not None and self.used >= len(self.picks):
            self.free.shuffle(items)
            return
        k = self._next(len(items))  # the branch: this order goes first (min keeps the first best)
        items.insert(0, items.pop(k))


class _Feed:
    """What the expert reads: the blind observation set last."""

    def __init__(self, first: np.ndarray) -> None:
        self.current = first

    @property
    def unwrapped(self) -> _Feed:
        return self

    def blind_observation(self) -> np.ndarray:
        return self.current.copy()


def rebuild_expert(blind: np.ndarray, actions: np.ndarray) -> tuple[BcmExpert, _Feed, _ScriptedDraws] | None:
    """The expert as it stood after the context: fed `blind` (L, 22), it makes exactly `actions` (L, 8).

    Depth-first over its draws; None if no branch reproduces the context (within MAX_REPLAYS).
    """
    stack: list[list[int]] = [[]]
    tries = 0
    while stack and tries < MAX_REPLAYS:
        picks = stack.pop()
        tries += 1
        draws = _ScriptedDraws(picks)
        feed = _Feed(blind[0])
        expert = BcmExpert()
        expert.reset(feed, rng=draws)
        try:
            for t in range(len(actions)):
                feed.current = blind[t]
                if not np.array_equal(expert.act(None, {}), actions[t]):
                    break
            else:
                return expert, feed, draws
        except _NeedChoice as e:
            stack.extend(picks + [k] for k in reversed(range(e.n)))
        except RuntimeError:  # a wrong branch may walk the expert into a state it gives up on
            continue
    return None


# --- the agent -----------------------------------------------------------------------------------
class BCMContextOracle:
    """Plans the rest of the episode with the rebuilt expert in a private simulation of the context."""

    def __init__(self, task: TaskSpec) -> None:
        self.task = task
        self._scene: Scene | None = None
        self._seed = 0
        self._blind_low, self._blind_high = obsmod.blind_bounds()
        self.last_knowledge: BcmKnowledge | None = None
        self.last_rebuilt = False  # whether the last plan came from the rebuilt expert
        self.last_divergence = math.inf  # max |private - given| over the current observation

    def reset(self, seed: int) -> None:
        self._seed = int(seed)

    def close(self) -> None:
        if self._scene is not None:
            self._scene.close()
        self._scene = None

    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        obs = np.asarray(observation, dtype=np.float32)
        ctx_obs = np.asarray(context.observations, dtype=np.float32).reshape(-1, obs.shape[-1])
        actions = np.asarray(context.actions, dtype=np.float32).reshape(-1, 8)
        if len(ctx_obs) != len(actions):
            raise AgentError(
                f"agent 'context-oracle': the context has {len(ctx_obs)} observations and "
                f"{len(actions)} actions; a BlindColorMatching context pairs them one to one."
            )
        knowledge = reconstruct(ctx_obs, obs)
        self.last_knowledge = knowledge
        full = obs.shape[-1] == obsmod.FULL_DIM
        blind = blind_from_full(np.concatenate([ctx_obs, obs[None]])) if full else np.concatenate([ctx_obs, obs[None]])
        rebuilt = rebuild_expert(blind, actions)
        config = self._configuration(knowledge, rebuilt[0].moves if rebuilt else None)
        self.last_rebuilt = rebuilt is not None and config is not None
        if rebuilt is None or config is None:
            return self._hold(obs, knowledge)
        expert, feed, draws = rebuilt
        draws.free = np.random.default_rng(self._seed)  # draws the context did not reveal (none, usually)
        return Plan(actions=self._continue(knowledge.layout(config), actions, blind[-1], expert, feed))

    # --- helpers ---------------------------------------------------------------------------------
    def _configuration(self, knowledge: BcmKnowledge, moves: tuple | None) -> Configuration | None:
        """The first configuration consistent with the knowledge (and with the expert's moves, if settled)."""
        configs = enumerate_configurations()
        pool = [int(i) for i in knowledge.candidates]
        if moves is not None:
            pool = [i for i in pool if configs[i].moves == moves] or [
                i for i in range(len(configs)) if configs[i].moves == moves
            ]
        return configs[pool[0]] if pool else None

    def _continue(
        self, layout: Layout, actions: np.ndarray, current: np.ndarray, expert: BcmExpert, feed: _Feed
    ) -> np.ndarray:
        if self._scene is None:  # one scene per agent, soft-reset per plan: making one is slow
            self._scene = Scene()
        scene = self._scene
        scene.set_layout(layout)
        tile_color = np.full(N_SPOTS, -1.0)
        for spot, color in zip(layout.config.tile_spots, layout.config.tile_colors):
            tile_color[spot] = color
        for a in actions:
            self._step(scene, a)
        sensed = self._blind(scene, layout, tile_color)
        self.last_divergence = float(np.max(np.abs(sensed - current)))
        plan = np.empty((self.task.horizon, 8), dtype=np.float32)
        for k in range(self.task.horizon):
            feed.current = sensed
            plan[k] = expert.act(None, {})
            self._step(scene, plan[k])
            sensed = self._blind(scene, layout, tile_color)
        space: Any = self.task.action_space  # a Box
        low, high = space.low, space.high
        return np.clip(plan, low, high)

    @staticmethod
    def _step(scene: Scene, action: np.ndarray) -> None:
        a = np.asarray(action, dtype=np.float64)  # as the env reads an action
        scene.control(a[:7] * JOINT_LIMITS, bool(a[7] > 0.0))

    def _blind(self, scene: Scene, layout: Layout, tile_color: np.ndarray) -> np.ndarray:
        snap = scene.snapshot()
        return obsmod.blind_observation(
            snap.q,
            snap.attached,
            snap.tip,
            snap.cube_pos,
            snap.cube_quat,
            layout.config.cube_colors,
            tile_color,
            SENSE_RADIUS,
            self._blind_low,
            self._blind_high,
        )

    def _hold(self, obs: np.ndarray, knowledge: BcmKnowledge) -> Plan:
        """Keep the current pose and suction (the memoryless plan)."""
        action = np.empty(8, dtype=np.float32)
        action[:7] = knowledge.q / JOINT_LIMITS
        action[7] = 1.0 if knowledge.holding else -1.0
        space: Any = self.task.action_space  # a Box
        action = np.clip(action, space.low, space.high)
        return Plan(actions=np.repeat(action[None], self.task.horizon, axis=0))
