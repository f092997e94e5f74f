"""The scripted motion-planning expert of Blind Color Matching (appendix D).

Two phases, as in the paper's figure 7(b):

1. **Explore.** Keep the configurations (of all 192) consistent with what has been sensed; while
   they disagree on the moves (which cube goes to which tile), visit a spot chosen at random
   (seeded; nearer spots likelier) among those whose content still differs, lower the tip over
   it until its floor (and the cube on it, if any) is sensed, and filter. Spots the adjacency
   rule settles are never visited: with tiles red, green and blue seen on alternate spots, every
   cube's colour follows. Three to five spots are visited.
2. **Solve.** In the order of least travel: go above a cube, lower the suction tip onto it, lift
   it, carry it to its tile, correct for where it hangs under the tip, lower it, release.

Decisions use only the blind observation (``env.blind_observation()``) and the public, nominal
geometry of the spots, so what the expert does is a function of what a policy could see. Motions
follow a reference tip trajectory in cylindrical coordinates (azimuth, radius, height) with
minimum-jerk timing; each reference point becomes joint targets by closed-form IK for a tool
pointing down (the measured tip lags, so it is never fed back into the IK). Azimuths stay inside
(-180, 180) degrees and are interpolated linearly, so joint 1 never swings through its +-170 degree
limit.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from pomdp_plan_bench.envs.bcm import observation as obsmod
from pomdp_plan_bench.envs.bcm.configurations import (
    consistent_indices,
    determined_moves,
    informative_spots,
)
from pomdp_plan_bench.envs.bcm.kinematics import (
    JOINT_LIMITS,
    SPOT_AZIMUTHS,
    SPOT_DISTANCE,
    tip_cylindrical,
    tool_down_ik,
)
from pomdp_plan_bench.envs.bcm.scene import CONTROL_HZ, CUBE_HALF, HOME_TIP

TRAVEL_HEIGHT = 0.2  # m, tip height for moving between spots (a held cube's bottom is ~6 cm lower)
SENSE_HEIGHT = 0.08  # m, tip height over a spot: its floor centre and a cube on it are both in range
APPROACH_GAP = 0.02  # m above a cube's top where the slow final descent starts
GRASP_GAP = 0.005  # m above a cube's top the final descent aims for (the grasp takes within 1 cm)
RELEASE_HEIGHT = 0.008  # m, a held cube's bottom above the floor when it is let go
HORIZONTAL_SPEED = 0.55  # m/s mean along a minimum-jerk segment
VERTICAL_SPEED = 0.28  # m/s mean
SLOW_SPEED = 0.06  # m/s mean for the final grasp descent
MIN_STEPS = 6
EXPLORE_SCALE = 1.0  # rad; a spot 57 degrees farther is e times less likely to be explored next
SENSE_WAIT = 40  # steps to wait for a sensing that should come at once
GRASP_TRIES = 4


def _min_jerk(u: float) -> float:
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


class BcmExpert:
    """Explore, infer, pick and place; `reset(env, seed)` after every `env.reset`."""

    def reset(self, env: Any, seed: int | None = None, rng: Any | None = None) -> None:
        """Bind to `env` (anything with ``unwrapped.blind_observation()``). `rng` replaces the seeded
        generator of the exploration and tie-breaking draws (it needs ``choice(n, p=)`` and
        ``shuffle(list)``): a planner that rebuilds a recorded run passes one repeating its choices."""
        self._env = env.unwrapped
        self._rng = np.random.default_rng(seed) if rng is None else rng
        self._ref = np.array(HOME_TIP, dtype=np.float64)  # (azimuth, radius, height) of the reference tip
        self._grasp = False
        self._sensed = self._env.blind_observation()
        self._script = self._run()
        self.visited: list[int] = []  # spots explored, in order
        self.moves: tuple[tuple[int, int], ...] | None = None
        self.finished = False

    def act(self, observation: Any, info: dict) -> np.ndarray:
        """(8,) float32 joint targets and suction signal for the current step."""
        self._sensed = self._env.blind_observation()
        try:
            return next(self._script)
        except StopIteration:
            self.finished = True
            return self._action()

    # --- primitives ----------------------------------------------------------------------------
    def _action(self) -> np.ndarray:
        a = np.empty(8, dtype=np.float32)
        a[:7] = tool_down_ik(*self._ref) / JOINT_LIMITS
        a[7] = 1.0 if self._grasp else -1.0
        return np.clip(a, -1.0, 1.0)

    def _move(
        self,
        azimuth: float,
        radius: float,
        height: float,
        speed: float | None = None,
        until: Callable[[], bool] | None = None,
    ) -> Iterator[np.ndarray]:
        """A minimum-jerk segment of the reference from where it is to the goal; stop early if `until()`."""
        start = self._ref.copy()
        goal = np.array([azimuth, radius, height])
        horizontal = abs(goal[0] - start[0]) * max(start[1], goal[1]) + abs(goal[1] - start[1])
        vertical = abs(goal[2] - start[2])
        seconds = max(horizontal / HORIZONTAL_SPEED, vertical / (speed or VERTICAL_SPEED))
        steps = max(MIN_STEPS, int(np.ceil(seconds * CONTROL_HZ)))
        for k in range(1, steps + 1):
            if until is not None and until():
                return
            self._ref = start + (goal - start) * _min_jerk(k / steps)
            yield self._action()

    def _wait(self, steps: int, until: Callable[[], bool] | None = None) -> Iterator[np.ndarray]:
        for _ in range(steps):
            if until is not None and until():
                return
            yield self._action()

    def _lift(self) -> Iterator[np.ndarray]:
        if self._ref[2] < TRAVEL_HEIGHT:
            yield from self._move(self._ref[0], self._ref[1], TRAVEL_HEIGHT)

    def _above(self, azimuth: float, radius: float) -> Iterator[np.ndarray]:
        yield from self._lift()
        yield from self._move(azimuth, radius, TRAVEL_HEIGHT)

    # --- what the blind observation says ---------------------------------------------------------
    def _floor(self) -> int:
        """Sensed floor: 0..2 a tile's colour, 3 bare, -1 nothing."""
        floor = self._sensed[obsmod.FLOOR]
        return int(np.argmax(floor)) if floor.any() else -1

    def _cube(self) -> tuple[int, np.ndarray] | None:
        """(colour, position) of the sensed cube, or None."""
        color = self._sensed[obsmod.CUBE_COLOR]
        if not color.any():
            return None
        return int(np.argmax(color)), self._sensed[obsmod.CUBE_POS].astype(np.float64)

    def _holding(self) -> bool:
        return bool(self._sensed[obsmod.HELD] > 0.5)

    def _spot_read(self) -> bool:
        floor = self._floor()
        return floor in (0, 1, 2) or (floor == obsmod.FLOOR_BARE and self._cube() is not None)

    # --- the script ------------------------------------------------------------------------------
    def _run(self) -> Iterator[np.ndarray]:
        facts: dict[int, int] = {}
        cube_xy: dict[int, np.ndarray] = {}
        candidates = consistent_indices({})
        while (moves := determined_moves(candidates)) is None:
            options = informative_spots(candidates, self.visited)
            # random, but near spots first: a sweep past the back (joint 1 cannot cross 180 degrees) is long
            cost = np.abs(SPOT_AZIMUTHS[options] - self._ref[0])
            weights = np.exp(-cost / EXPLORE_SCALE)
            spot = options[int(self._rng.choice(len(options), p=weights / weights.sum()))]
            yield from self._above(SPOT_AZIMUTHS[spot], SPOT_DISTANCE)
            yield from self._move(SPOT_AZIMUTHS[spot], SPOT_DISTANCE, SENSE_HEIGHT)
            yield from self._wait(SENSE_WAIT, until=self._spot_read)
            floor, cube = self._floor(), self._cube()
            if floor == obsmod.FLOOR_BARE and cube is not None:
                facts[spot] = cube[0]
                cube_xy[spot] = cube[1][:2]
            elif floor in (0, 1, 2):
                facts[spot] = 3 + floor
            else:
                raise RuntimeError(f"BcmExpert: nothing sensed over spot {spot} (tip reference {self._ref}).")
            self.visited.append(spot)
            candidates = consistent_indices(facts, candidates)
            if len(candidates) == 0:
                raise RuntimeError(f"BcmExpert: sensed contents {facts} match no configuration.")
        self.moves = moves
        for cube_spot, tile_spot in self._shortest_order(moves):
            yield from self._pick(cube_spot, cube_xy.get(cube_spot))
            yield from self._place(tile_spot)
        yield from self._lift()

    def _shortest_order(self, moves: tuple[tuple[int, int], ...]) -> tuple[tuple[int, int], ...]:
        """The order of the moves with the least azimuth travel from here (ties: the seed decides)."""
        orders = list(itertools.permutations(moves))
        self._rng.shuffle(orders)

        def travel(order: tuple[tuple[int, int], ...]) -> float:
            here, total = self._ref[0], 0.0
            for cube_spot, tile_spot in order:
                total += abs(SPOT_AZIMUTHS[cube_spot] - here) + abs(SPOT_AZIMUTHS[tile_spot] - SPOT_AZIMUTHS[cube_spot])
                here = SPOT_AZIMUTHS[tile_spot]
            return total

        return min(orders, key=travel)

    def _pick(self, spot: int, xy: np.ndarray | None) -> Iterator[np.ndarray]:
        if xy is None:  # inferred, never seen: look at it first to learn where exactly it stands
            yield from self._above(SPOT_AZIMUTHS[spot], SPOT_DISTANCE)
            yield from self._move(SPOT_AZIMUTHS[spot], SPOT_DISTANCE, SENSE_HEIGHT)
            yield from self._wait(SENSE_WAIT, until=lambda: self._cube() is not None)
            cube = self._cube()
            if cube is None:
                raise RuntimeError(f"BcmExpert: no cube sensed over spot {spot}, which the inference says holds one.")
            xy = cube[1][:2]
            azimuth, radius = tip_cylindrical(xy)
            yield from self._move(azimuth, radius, SENSE_HEIGHT)
        else:
            azimuth, radius = tip_cylindrical(xy)
            yield from self._above(azimuth, radius)
        top = 2.0 * CUBE_HALF
        yield from self._move(azimuth, radius, top + APPROACH_GAP)
        self._grasp = True
        for attempt in range(GRASP_TRIES):
            yield from self._move(
                azimuth, radius, top + GRASP_GAP - 0.003 * attempt, speed=SLOW_SPEED, until=self._holding
            )
            yield from self._wait(10, until=self._holding)
            if self._holding():
                break
        else:
            raise RuntimeError(f"BcmExpert: the cube at spot {spot} could not be grasped.")
        yield from self._lift()

    def _place(self, spot: int) -> Iterator[np.ndarray]:
        yield from self._above(SPOT_AZIMUTHS[spot], SPOT_DISTANCE)
        yield from self._wait(6)
        cube = self._cube()
        if cube is None or not self._holding():
            raise RuntimeError(f"BcmExpert: lost the cube on the way to spot {spot}.")
        tip_xy = SPOT_DISTANCE * np.array([np.cos(self._ref[0]), np.sin(self._ref[0])])
        target = tip_xy + (tip_xy - cube[1][:2])  # so that the cube's centre, not the tip, lands on the tile centre
        azimuth, radius = tip_cylindrical(target)
        yield from self._move(azimuth, radius, TRAVEL_HEIGHT)
        hang = self._ref[2] - cube[1][2]  # tip height minus cube centre height while held
        yield from self._move(azimuth, radius, RELEASE_HEIGHT + CUBE_HALF + hang)
        yield from self._wait(4)
        self._grasp = False
        yield from self._wait(8)
        yield from self._lift()
