"""Closed-form IK of the KUKA iiwa against PyBullet's forward kinematics, and the hexagon's reach."""

import numpy as np
import pytest

from pomdp_plan_bench.envs.bcm.kinematics import (
    JOINT_LIMITS,
    SPOT_AZIMUTHS,
    SPOT_DISTANCE,
    Unreachable,
    tool_down_ik,
)
from pomdp_plan_bench.envs.bcm.scene import Scene


@pytest.fixture(scope="module")
def scene():
    s = Scene()
    yield s
    s.close()


def _tip_and_axis(scene: Scene, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = scene.client
    for j in range(7):
        c.resetJointState(scene.robot, j, float(q[j]))
    link = c.getLinkState(scene.robot, 6, computeForwardKinematics=True)
    z_axis = np.array(c.getMatrixFromQuaternion(link[5])).reshape(3, 3)[:, 2]
    return scene.snapshot().tip, z_axis


@pytest.mark.parametrize("azimuth", list(SPOT_AZIMUTHS) + [0.0])
@pytest.mark.parametrize(
    "radius, height", [(SPOT_DISTANCE, 0.055), (SPOT_DISTANCE, 0.08), (SPOT_DISTANCE, 0.2), (0.45, 0.35)]
)
def test_ik_puts_the_tip_there_pointing_down(scene, azimuth, radius, height):
    q = tool_down_ik(azimuth, radius, height)
    assert np.all(np.abs(q) <= JOINT_LIMITS)
    tip, axis = _tip_and_axis(scene, q)
    want = np.array([radius * np.cos(azimuth), radius * np.sin(azimuth), height])
    np.testing.assert_allclose(tip, want, atol=1e-6)
    np.testing.assert_allclose(axis, [0.0, 0.0, -1.0], atol=1e-6)


def test_targets_out_of_reach_raise():
    with pytest.raises(Unreachable):
        tool_down_ik(0.0, 1.2, 0.05)  # beyond the stretched arm
    with pytest.raises(Unreachable):
        tool_down_ik(0.0, 0.05, 0.45)  # the wrist too near the shoulder: joint 4 past 120 degrees
