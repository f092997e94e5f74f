"""The two observation vectors of Blind Color Matching (appendix D), built from a scene Snapshot (pure).

Blind (POMDP, 22, the task's observation)::

    [0:7]   joint positions (rad)
    [7]     1.0 while a cube is held, else 0.0
    [8:11]  sensed cube position (m)             } the cube whose centre is nearest the tip and
    [11:15] sensed cube orientation (x, y, z, w) } within SENSE_RADIUS of it; all ten zero
    [15:18] sensed cube colour, one-hot r, g, b  } when no cube is that close
    [18:22] sensed floor: one-hot red, green, blue tile, or "bare" (a spot without a tile, where
            a cube started); all zero when no spot's floor centre is within SENSE_RADIUS of the tip

Full state (MDP, 43, for oracles and debugging)::

    [0:7]   joint positions      [7:10]  one-hot of the cube held (zeros when none)
    [10:13] tip position         [13:37] per cube i: position (3), orientation (4), colour index (1)
    [37:43] per spot: colour index of its tile (0 red, 1 green, 2 blue) or -1 where no tile lies

Every entry is clipped to the space's bounds (positions to a 3 m x 3 m x 1.7 m box around the
robot; a cube knocked farther away reads as on its edge).
"""

from __future__ import annotations

import math

import numpy as np

from pomdp_plan_bench.envs.bcm.kinematics import JOINT_LIMITS, SPOT_XY

BLIND_DIM = 22
FULL_DIM = 43
Q = slice(0, 7)
HELD = 7
CUBE_POS = slice(8, 11)
CUBE_QUAT = slice(11, 15)
CUBE_COLOR = slice(15, 18)
FLOOR = slice(18, 22)
FLOOR_BARE = 3  # index inside FLOOR
POS_LOW = np.array([-1.5, -1.5, -0.1])
POS_HIGH = np.array([1.5, 1.5, 1.6])
_NO_CUBE = [0.0] * 10  # the sensed-cube entries when no cube is near the tip
_SPOT_XY_LIST = [tuple(xy) for xy in SPOT_XY.tolist()]  # (6,) of (x, y): the spots as Python floats


def blind_bounds() -> tuple[np.ndarray, np.ndarray]:
    """(22,), (22,) float32 bounds of the blind observation."""
    low = np.zeros(BLIND_DIM)
    high = np.ones(BLIND_DIM)
    low[Q], high[Q] = -JOINT_LIMITS, JOINT_LIMITS
    low[CUBE_POS], high[CUBE_POS] = POS_LOW, POS_HIGH
    low[CUBE_QUAT] = -1.0
    return low.astype(np.float32), high.astype(np.float32)


def full_bounds() -> tuple[np.ndarray, np.ndarray]:
    """(43,), (43,) float32 bounds of the full state."""
    low = np.zeros(FULL_DIM)
    high = np.ones(FULL_DIM)
    low[0:7], high[0:7] = -JOINT_LIMITS, JOINT_LIMITS
    low[10:13], high[10:13] = POS_LOW, POS_HIGH
    for i in range(3):
        b = 13 + 8 * i
        low[b : b + 3], high[b : b + 3] = POS_LOW, POS_HIGH
        low[b + 3 : b + 7] = -1.0
        high[b + 7] = 2.0
    low[37:43], high[37:43] = -1.0, 2.0
    return low.astype(np.float32), high.astype(np.float32)


def sensed_cube(tip: np.ndarray, cube_pos: np.ndarray, radius: float) -> int:
    """Index of the cube whose centre is nearest the tip within `radius`, or -1.

    Scalar float64 arithmetic on 3 cubes, in the order numpy's norm sums ((dx² + dy²) + dz²), so
    the distances are the ones `np.linalg.norm(cube_pos - tip, axis=1)` gives, bit for bit; the
    first of equal distances wins and a NaN distance senses nothing, as with `np.argmin`.
    """
    tx, ty, tz = tip.tolist()
    best, best_d = -1, math.inf
    for i, (x, y, z) in enumerate(cube_pos.tolist()):
        dx, dy, dz = x - tx, y - ty, z - tz
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        if d != d:  # NaN: argmin would pick it, and NaN < radius is False
            return -1
        if d < best_d:
            best, best_d = i, d
    return best if best_d < radius else -1


def sensed_spot(tip: np.ndarray, radius: float) -> int:
    """Index of the spot whose floor centre (z = 0) is nearest the tip within `radius`, or -1.

    The distance sqrt((dx² + dy²) + z²) in scalar float64, as the array expression computed it.
    """
    tx, ty, tz = tip.tolist()
    z2 = tz * tz
    best, best_d = -1, math.inf
    for s, (x, y) in enumerate(_SPOT_XY_LIST):
        dx, dy = x - tx, y - ty
        d = math.sqrt(dx * dx + dy * dy + z2)
        if d != d:
            return -1
        if d < best_d:
            best, best_d = s, d
    return best if best_d < radius else -1


def blind_observation(
    q: np.ndarray,
    held: int,
    tip: np.ndarray,
    cube_pos: np.ndarray,
    cube_quat: np.ndarray,
    cube_colors: tuple[int, ...],
    spot_tile_color: np.ndarray,
    radius: float,
    low: np.ndarray,
    high: np.ndarray,
) -> np.ndarray:
    """(22,) float32; spot_tile_color (6,) is each spot's tile colour or -1.

    Built as a list of Python floats and made an array once: on 22 values, numpy's per-slice
    assignments cost more than the numbers themselves.
    """
    values = q.tolist()
    values.append(1.0 if held >= 0 else 0.0)
    i = sensed_cube(tip, cube_pos, radius)
    if i >= 0:
        values += cube_pos[i].tolist()
        values += cube_quat[i].tolist()
        color = [0.0, 0.0, 0.0]
        color[cube_colors[i]] = 1.0
        values += color
    else:
        values += _NO_CUBE
    floor = [0.0, 0.0, 0.0, 0.0]
    s = sensed_spot(tip, radius)
    if s >= 0:
        color_index = int(spot_tile_color[s])
        floor[color_index if color_index >= 0 else FLOOR_BARE] = 1.0
    values += floor
    # Rounded to float32, then clipped to the float32 bounds: the same as clipping in float64 first,
    # since rounding is monotonic and the bounds are float32 values.
    out = np.array(values, dtype=np.float32)  # (22,)
    np.maximum(out, low, out=out)  # np.clip(out, low, high) without its Python wrapper
    np.minimum(out, high, out=out)
    return out


def full_state(
    q: np.ndarray,
    held: int,
    tip: np.ndarray,
    cube_pos: np.ndarray,
    cube_quat: np.ndarray,
    cube_colors: tuple[int, ...],
    spot_tile_color: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
) -> np.ndarray:
    """(43,) float32."""
    out = np.zeros(FULL_DIM)
    out[0:7] = q
    if held >= 0:
        out[7 + held] = 1.0
    out[10:13] = tip
    for i in range(3):
        b = 13 + 8 * i
        out[b : b + 3] = cube_pos[i]
        out[b + 3 : b + 7] = cube_quat[i]
        out[b + 7] = cube_colors[i]
    out[37:43] = spot_tile_color
    return np.clip(out, low, high).astype(np.float32)
