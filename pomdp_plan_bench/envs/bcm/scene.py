"""The PyBullet world of Blind Color Matching: loaded once per env, soft-reset between episodes.

One ``BulletClient`` in DIRECT mode per scene, so several envs live in one process. The world is a
plane, the KUKA iiwa (pybullet_data ``kuka_iiwa/model.urdf``, fixed base at the origin), three
cubes and three flat floor tiles on six hexagon spots (see kinematics.SPOT_XY), and a grey marker
under every spot for the renderer. Tiles and markers are visual only (no collision shape), so a
cube on a tile rests on the plane.

Soft reset (``set_layout``) puts the robot back with resetJointState, moves and recolours the tiles
(resetBasePositionAndOrientation, changeVisualShape) and makes the three cubes anew (removeBody,
createMultiBody with shapes made once): about 0.4 ms, against ~30 ms for a new client loading
the world, and bit-identical to a fresh client (tested).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from pomdp_plan_bench.envs.bcm.configurations import N_SPOTS, Configuration
from pomdp_plan_bench.envs.bcm.kinematics import SPOT_XY, TIP_OFFSET, tool_down_ik

CONTROL_HZ = 60
# Layouts (episodes) a scene serves before the env makes a new one (slow beside a reset): Bullet
# frees the bodies a layout makes only with its client, so without renewal RSS grows with every
# reset (tests/envs/test_bcm_env.py holds it level).
SCENE_RENEW_LAYOUTS = 1000
SUBSTEPS = 4  # physics steps of 1/240 s per control step
PHYSICS_DT = 1.0 / (CONTROL_HZ * SUBSTEPS)
CUBE_HALF = 0.025  # m; 5 cm cubes
CUBE_MASS = 0.2  # kg
TILE_HALF = 0.07  # m; 14 cm square tiles
SENSE_RADIUS = 0.10  # m around the tip: a cube's centre or a spot's floor centre inside it is sensed
ATTACH_DISTANCE = 0.01  # m between link 7 and a cube's surface for the suction grasp to take hold
CUBE_JITTER_XY = 0.02  # m; each cube's centre is moved by U(-0.02, 0.02) in x and in y
CUBE_JITTER_YAW = math.pi / 6  # rad; each cube's yaw is U(-30, 30) degrees
PLACED_HEIGHT = CUBE_HALF + 0.01  # a cube counts as resting when its centre is this low or lower
PLACED_SPEED = 0.05  # m/s; ... and it moves slower than this
MOTOR_FORCE = 300.0  # N m, the URDF's effort limit
POSITION_GAIN = 0.3
HOME_TIP = (0.0, 0.45, 0.35)  # (azimuth, radius, height) of the tip at the start of an episode
HOME_Q = tool_down_ik(*HOME_TIP)  # (7,)
RGBA = np.array([[0.85, 0.15, 0.15, 1.0], [0.15, 0.7, 0.2, 1.0], [0.15, 0.3, 0.9, 1.0]])  # red, green, blue
MARKER_RGBA = [0.6, 0.6, 0.6, 1.0]
ROBOT_LINK_TIP = 6  # lbr_iiwa_link_7


@contextlib.contextmanager
def quiet_fds() -> Iterator[None]:
    """Silence C-level stdout/stderr (pybullet prints its build time on import and argv on connect)."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no fd 1 or 2 (a daemon): nothing to silence
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


with quiet_fds():
    import pybullet
    import pybullet_data
    from pybullet_utils.bullet_client import BulletClient


@dataclass(frozen=True)
class Layout:
    """Where everything of one episode stands: a configuration plus the seeded jitter."""

    config: Configuration
    cube_xy: np.ndarray  # (3, 2) world x, y of cube i's centre
    cube_yaw: np.ndarray  # (3,) rad

    @classmethod
    def sample(cls, config: Configuration, rng: np.random.Generator) -> Layout:
        """The configuration with cube positions and yaws jittered by `rng`."""
        offsets = rng.uniform(-CUBE_JITTER_XY, CUBE_JITTER_XY, size=(3, 2))
        yaw = rng.uniform(-CUBE_JITTER_YAW, CUBE_JITTER_YAW, size=3)
        return cls(config, SPOT_XY[list(config.cube_spots)] + offsets, yaw)


@dataclass(frozen=True)
class Snapshot:
    """The dynamic state read once per control step (every array float64)."""

    q: np.ndarray  # (7,) joint positions
    tip: np.ndarray  # (3,) tip (flange face centre) position
    cube_pos: np.ndarray  # (3, 3)
    cube_quat: np.ndarray  # (3, 4) x, y, z, w
    cube_vel: np.ndarray  # (3, 3) linear velocity
    attached: int  # index of the cube held, or -1


@dataclass(frozen=True)
class Grip:
    """A suction grasp: cube index and its pose in link 7's centre-of-mass frame."""

    cube: int
    parent_pos: tuple[float, float, float]
    parent_orn: tuple[float, float, float, float]


@dataclass(frozen=True)
class Checkpoint:
    """A saved pybullet state and the grasp held then."""

    state_id: int
    grip: Grip | None


_FORCES = [MOTOR_FORCE] * 7
_GAINS = [POSITION_GAIN] * 7


class Scene:
    """The pybullet world; every call goes through this scene's own client."""

    def __init__(self) -> None:
        with quiet_fds():  # connect and URDF loading print to the C streams
            self.client = BulletClient(connection_mode=pybullet.DIRECT)
            c = self.client
            c.setAdditionalSearchPath(pybullet_data.getDataPath())
            self.plane = c.loadURDF("plane.urdf")
            self.robot = c.loadURDF("kuka_iiwa/model.urdf", useFixedBase=True)
        c.setPhysicsEngineParameter(fixedTimeStep=PHYSICS_DT, numSubSteps=0, deterministicOverlappingPairs=1)
        c.setGravity(0, 0, -9.81)
        self._cube_shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[CUBE_HALF] * 3)
        self._cube_visuals = [
            c.createVisualShape(pybullet.GEOM_BOX, halfExtents=[CUBE_HALF] * 3, rgbaColor=list(RGBA[k]))
            for k in range(3)
        ]
        self.cubes: list[int] = []  # made by set_layout
        tile_vis = [
            c.createVisualShape(pybullet.GEOM_BOX, halfExtents=[TILE_HALF, TILE_HALF, 0.001], rgbaColor=list(RGBA[i]))
            for i in range(3)
        ]
        self.tiles = [c.createMultiBody(0.0, -1, tile_vis[i], basePosition=[1.0 * i, 6.0, 3.0]) for i in range(3)]
        marker_vis = c.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=[TILE_HALF, TILE_HALF, 0.0005], rgbaColor=MARKER_RGBA
        )
        for s in range(N_SPOTS):
            c.createMultiBody(0.0, -1, marker_vis, basePosition=[*SPOT_XY[s], 0.0005])
        self.joints = list(range(7))
        for j in self.joints:
            c.resetJointState(self.robot, j, HOME_Q[j], 0.0)
        self.constraint: int | None = None
        self.attached = -1
        self.grip: Grip | None = None
        self.layout: Layout | None = None
        self.layouts_set = 0  # Bullet keeps memory per body made, freed only with the client (see set_layout)
        # functools.partials bound once: BulletClient.__getattr__ builds a new one on every call
        self._step_sim = c.stepSimulation
        self._motors = c.setJointMotorControlArray
        self._joint_states = c.getJointStates
        self._link_state = c.getLinkState
        self._base_pose = c.getBasePositionAndOrientation
        self._base_vel = c.getBaseVelocity
        self._closest = c.getClosestPoints

    # --- episode set-up -------------------------------------------------------------------------
    def set_layout(self, layout: Layout) -> None:
        """Soft reset: the robot at home, at rest, nothing held; cubes and tiles as `layout` says."""
        c = self.client
        self.release()
        # The cubes are made anew every episode, the last made first removed so that Bullet's
        # object arrays keep their order: Bullet keeps contact manifolds (and their warm-start
        # impulses) across resetBasePositionAndOrientation, and removing a body is what drops them,
        # so an episode never depends on the one before (tested bit for bit against a fresh client).
        # Bullet's server keeps a record of every body it made (removeBody does not free it), so the
        # env renews the whole scene every SCENE_RENEW_LAYOUTS layouts to bound its memory.
        for cube in reversed(self.cubes):
            c.removeBody(cube)
        config = layout.config
        self.cubes = []
        for i in range(3):
            quat = c.getQuaternionFromEuler([0.0, 0.0, float(layout.cube_yaw[i])])
            self.cubes.append(
                c.createMultiBody(
                    CUBE_MASS,
                    self._cube_shape,
                    self._cube_visuals[config.cube_colors[i]],
                    basePosition=[*layout.cube_xy[i], CUBE_HALF],
                    baseOrientation=quat,
                )
            )
        for j in self.joints:
            c.resetJointState(self.robot, j, HOME_Q[j], 0.0)
        for i, tile in enumerate(self.tiles):
            c.resetBasePositionAndOrientation(tile, [*SPOT_XY[config.tile_spots[i]], 0.001], [0.0, 0.0, 0.0, 1.0])
            c.changeVisualShape(tile, -1, rgbaColor=list(RGBA[config.tile_colors[i]]))
        self.layout = layout
        self.layouts_set += 1

    # --- control --------------------------------------------------------------------------------
    def control(self, q_target: np.ndarray | list[float], grasp: bool) -> None:
        """One control step: grasp or release first (on the state the agent saw), then SUBSTEPS of physics."""
        if grasp and self.attached < 0:
            cube = self._touching_cube()
            if cube >= 0:
                self._attach(cube)
        elif not grasp and self.attached >= 0:
            self.release()
        self._motors(
            self.robot,
            self.joints,
            pybullet.POSITION_CONTROL,
            targetPositions=q_target.tolist() if isinstance(q_target, np.ndarray) else q_target,
            forces=_FORCES,
            positionGains=_GAINS,
        )
        for _ in range(SUBSTEPS):
            self._step_sim()

    def _touching_cube(self) -> int:
        """The nearest cube within ATTACH_DISTANCE of link 7, or -1."""
        best, best_d = -1, ATTACH_DISTANCE
        for i, cube in enumerate(self.cubes):
            points = self._closest(self.robot, cube, ATTACH_DISTANCE, ROBOT_LINK_TIP, -1)
            for pt in points or ():
                if pt[8] <= best_d:
                    best, best_d = i, pt[8]
        return best

    def _attach(self, i: int) -> None:
        c = self.client
        # The parent frame is relative to link 7's centre of mass (getLinkState[0:2]), not its URDF frame.
        link = self._link_state(self.robot, ROBOT_LINK_TIP, computeForwardKinematics=True)
        pos, orn = self._base_pose(self.cubes[i])
        inv_pos, inv_orn = c.invertTransform(link[0], link[1])
        rel_pos, rel_orn = c.multiplyTransforms(inv_pos, inv_orn, pos, orn)
        self._make_grip(Grip(i, tuple(rel_pos), tuple(rel_orn)))

    def _make_grip(self, grip: Grip) -> None:
        self.constraint = self.client.createConstraint(
            self.robot,
            ROBOT_LINK_TIP,
            self.cubes[grip.cube],
            -1,
            pybullet.JOINT_FIXED,
            [0.0, 0.0, 0.0],
            grip.parent_pos,
            [0.0, 0.0, 0.0],
            grip.parent_orn,
            [0.0, 0.0, 0.0, 1.0],
        )
        self.attached = grip.cube
        self.grip = grip

    def release(self) -> None:
        """Drop whatever is held (restoreState keeps constraints made after saveState: remove it here)."""
        if self.constraint is not None:
            self.client.removeConstraint(self.constraint)
        self.constraint = None
        self.attached = -1
        self.grip = None

    # --- checkpoints ----------------------------------------------------------------------------
    def checkpoint(self) -> Checkpoint:
        """Save the dynamic state in memory (saveState serialises the world: slow beside a step)."""
        return Checkpoint(self.client.saveState(), self.grip)

    def restore(self, checkpoint: Checkpoint) -> None:
        """Go back to `checkpoint`. Constraints are no part of a saved state (restoreState keeps those
        of now), so the grasp of now is removed and the one of then made again with its frames."""
        self.release()
        self.client.restoreState(checkpoint.state_id)
        if checkpoint.grip is not None:
            self._make_grip(checkpoint.grip)

    def discard(self, checkpoint: Checkpoint) -> None:
        """Free a checkpoint's memory."""
        if self.client is not None:
            self.client.removeState(checkpoint.state_id)

    # --- reading the world ----------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """Joint positions, tip, cube poses and velocities now."""
        q = np.array([s[0] for s in self._joint_states(self.robot, self.joints)])
        link = self._link_state(self.robot, ROBOT_LINK_TIP, computeForwardKinematics=True)
        (fx, fy, fz), (x, y, z, w) = link[4], link[5]
        # the tip is TIP_OFFSET along link 7's z axis (third column of its rotation matrix); scalar
        # arithmetic on pybullet's tuples, the same float64 operations as on arrays, at a tenth of the cost
        tip = np.array(
            [
                fx + TIP_OFFSET * (2.0 * (x * z + w * y)),
                fy + TIP_OFFSET * (2.0 * (y * z - w * x)),
                fz + TIP_OFFSET * (1.0 - 2.0 * (x * x + y * y)),
            ]
        )
        base_pose, base_vel = self._base_pose, self._base_vel
        rows = []  # per cube: position (3), orientation (4), linear velocity (3), as one array
        for cube in self.cubes:
            p, o = base_pose(cube)
            rows.append((*p, *o, *base_vel(cube)[0]))
        cubes = np.array(rows).reshape(-1, 10)
        return Snapshot(q, tip, cubes[:, 0:3], cubes[:, 3:7], cubes[:, 7:10], self.attached)

    def render(self, width: int = 128, height: int = 128) -> np.ndarray:
        """(height, width, 3) uint8 RGB from a fixed camera, TinyRenderer (no GPU, no display)."""
        c = self.client
        view = c.computeViewMatrix(
            cameraEyePosition=[0.0, -0.75, 1.6], cameraTargetPosition=[0.0, 0.0, 0.0], cameraUpVector=[0.0, 0.0, 1.0]
        )
        proj = c.computeProjectionMatrixFOV(fov=58.0, aspect=width / height, nearVal=0.05, farVal=5.0)
        _, _, rgba, _, _ = c.getCameraImage(width, height, view, proj, renderer=pybullet.ER_TINY_RENDERER)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def close(self) -> None:
        """Disconnect the client (safe to call twice)."""
        client = getattr(self, "client", None)
        if client is not None and client._client >= 0:
            with contextlib.suppress(Exception):
                client.disconnect()
        self.client = None
