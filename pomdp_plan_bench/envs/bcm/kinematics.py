"""Closed-form inverse kinematics of the KUKA iiwa (pybullet_data ``kuka_iiwa/model.urdf``) for a tool
pointing straight down, and the hexagon geometry of the Blind Color Matching scene (pure numpy).

With joints 3, 5 and 7 at zero the arm lies in the vertical plane at azimuth ``q1``; joints 2, 4 and 6
are then a planar three-link chain (shoulder at height 0.36 m, links 0.42 m, 0.40 m and 0.126 m from
joint 6 to the tip). In that plane a link's direction is measured from the vertical, positive toward
the target: the upper arm at ``q2``, the forearm at ``q2 - q4``, the tool at ``q2 - q4 + q6``, which is
pi for a tool pointing down. The elbow-up solution keeps every joint inside its limits for targets
whose wrist lies 0.41..0.82 m from the shoulder (joint 4 is limited to +-120 degrees).
"""

from __future__ import annotations

import math

import numpy as np

SHOULDER_HEIGHT = 0.36  # joint 1 at 0.1575 m + joint 2 at 0.2025 m
UPPER_ARM = 0.42  # joint 2 -> joint 4
FOREARM = 0.40  # joint 4 -> joint 6
TIP_OFFSET = 0.045  # link 7's frame -> the face of its flange, along the link's z axis
TOOL = 0.081 + TIP_OFFSET  # joint 6 -> the tip
JOINT_LIMITS = np.array(
    [2.96705972839, 2.09439510239, 2.96705972839, 2.09439510239, 2.96705972839, 2.09439510239, 3.05432619099]
)  # (7,) symmetric, from the URDF

# The hexagon: spot s at azimuth 30 + 60 s degrees, wrapped into (-180, 180] so that no spot sits on
# joint 1's +-170 degree limit and an azimuth interpolation between two spots never crosses 180.
SPOT_DISTANCE = 0.6  # m from the robot's axis; adjacent spots are also 0.6 m apart
SPOT_AZIMUTHS = np.array([math.radians(a) for a in (30.0, 90.0, 150.0, -150.0, -90.0, -30.0)])  # (6,)
SPOT_XY = SPOT_DISTANCE * np.stack([np.cos(SPOT_AZIMUTHS), np.sin(SPOT_AZIMUTHS)], axis=1)  # (6, 2)


class Unreachable(ValueError):
    """A tip target outside the arm's workspace for a downward tool."""


def tool_down_ik(azimuth: float, radius: float, height: float) -> np.ndarray:
    """(7,) joint positions that put the tip at (radius, azimuth, height), tool pointing down."""
    wr, wz = radius, height + TOOL - SHOULDER_HEIGHT  # wrist (joint 6) relative to the shoulder
    d = math.hypot(wr, wz)
    if not (abs(UPPER_ARM - FOREARM) < d < UPPER_ARM + FOREARM):
        raise Unreachable(
            f"tip target (azimuth {azimuth:.3f}, radius {radius:.3f}, height {height:.3f}) is out of reach"
        )
    alpha = math.acos((UPPER_ARM**2 + d * d - FOREARM**2) / (2.0 * UPPER_ARM * d))
    a = math.atan2(wr, wz) - alpha  # elbow up: the upper arm leans less than the line to the wrist
    f = math.atan2(wr - UPPER_ARM * math.sin(a), wz - UPPER_ARM * math.cos(a))
    q = np.array([azimuth, a, 0.0, a - f, 0.0, math.pi - f, 0.0])
    if np.any(np.abs(q) > JOINT_LIMITS):
        raise Unreachable(
            f"tip target (azimuth {azimuth:.3f}, radius {radius:.3f}, height {height:.3f}) needs joints {np.round(q, 3)} beyond the limits"
        )
    return q


def tip_cylindrical(xy: np.ndarray) -> tuple[float, float]:
    """(azimuth, radius) of a point's (x, y)."""
    return math.atan2(float(xy[1]), float(xy[0])), math.hypot(float(xy[0]), float(xy[1]))
