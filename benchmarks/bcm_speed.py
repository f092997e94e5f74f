"""BlindColorMatching speed: control steps/s, expert episodes/s, resets (figures, not assertions).

    python benchmarks/bcm_speed.py                 # 8 expert episodes
    python benchmarks/bcm_speed.py --episodes 32

Prints wall and CPU time (CPU time is the robust figure on a machine shared with other jobs):
(1) control steps/s of env.step alone (4 physics substeps each), and its CPU time against the
PyBullet calls a step needs (the same calls on a twin env fed the same actions, in alternating
blocks of steps, so both see the same load; target <= 1.25x), (2) the expert's episodes/s,
steps per episode and success, (3) a plan-mode reset, new (the expert runs) and cached, and
(4) the soft reset against a new client loading the world.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pybullet

from pomdp_plan_bench.envs.bcm import scene as scenemod
from pomdp_plan_bench.envs.bcm.env import BlindColorMatchingEnv
from pomdp_plan_bench.envs.bcm.kinematics import JOINT_LIMITS
from pomdp_plan_bench.envs.bcm.scene import Scene
from pomdp_plan_bench.experts.bcm_expert import BcmExpert


def _clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _since(start: tuple[float, float]) -> tuple[float, float]:
    wall, cpu = _clock()
    return wall - start[0], cpu - start[1]


def _actions(obs: np.ndarray, steps: int) -> np.ndarray:
    """Small random joint targets around the start pose, so the arm moves and nothing is grasped."""
    rng = np.random.default_rng(0)
    actions = np.clip(np.append(obs[:7] / JOINT_LIMITS, -1.0) + rng.normal(0.0, 0.02, (steps, 8)), -1, 1)
    actions[:, 7] = -1.0
    return actions.astype(np.float32)


def step_rate(steps: int) -> None:
    env = BlindColorMatchingEnv(mode="explore", max_episode_steps=steps + 1)
    obs, _ = env.reset(seed=0)
    actions = _actions(obs, steps)
    start = _clock()
    for a in actions:
        env.step(a)
    wall, cpu = _since(start)
    print(
        f"env.step: {steps / wall:8.0f} steps/s wall, {steps / cpu:8.0f} steps/s CPU ({1e6 * cpu / steps:.0f} us CPU per step)"
    )
    env.close()


def pybullet_share(steps: int, block: int = 50) -> None:
    """CPU time of env.step against the PyBullet calls it makes (motors, substeps, joint, link and
    cube reads), the latter replayed on a twin env with the same actions, in alternating blocks."""
    env = BlindColorMatchingEnv(mode="explore", max_episode_steps=steps + 1)
    twin = BlindColorMatchingEnv(mode="explore", max_episode_steps=steps + 1)
    obs, _ = env.reset(seed=0)
    twin.reset(seed=0)
    actions = _actions(obs, steps)
    targets = [(a[:7] * JOINT_LIMITS).tolist() for a in actions]
    sc = twin._scene
    robot, joints, cubes, link = sc.robot, sc.joints, list(sc.cubes), scenemod.ROBOT_LINK_TIP
    forces, gains = [scenemod.MOTOR_FORCE] * 7, [scenemod.POSITION_GAIN] * 7
    motors, sim, joint_states, link_state = sc._motors, sc._step_sim, sc._joint_states, sc._link_state
    base_pose, base_vel = sc._base_pose, sc._base_vel
    env_cpu = bullet_cpu = 0.0
    for lo in range(0, steps, block):
        start = time.process_time()
        for a in actions[lo : lo + block]:
            env.step(a)
        env_cpu += time.process_time() - start
        start = time.process_time()
        for q in targets[lo : lo + block]:
            motors(robot, joints, pybullet.POSITION_CONTROL, targetPositions=q, forces=forces, positionGains=gains)
            for _ in range(scenemod.SUBSTEPS):
                sim()
            joint_states(robot, joints)
            link_state(robot, link, computeForwardKinematics=True)
            for cube in cubes:
                base_pose(cube)
                base_vel(cube)
        bullet_cpu += time.process_time() - start
    ratio = env_cpu / bullet_cpu
    print(
        f"env.step against its PyBullet calls: {1e6 * env_cpu / steps:.0f} us against {1e6 * bullet_cpu / steps:.0f} us "
        f"CPU a step, {ratio:.2f}x (target <= 1.25x: {'met' if ratio <= 1.25 else 'NOT met'})"
    )
    env.close()
    twin.close()


def expert_rate(episodes: int) -> None:
    env = BlindColorMatchingEnv(mode="explore", split="all")
    lengths, solved = [], 0
    start = _clock()
    for seed in range(episodes):
        obs, info = env.reset(seed=seed)
        expert = BcmExpert()
        expert.reset(env, seed=seed)
        for t in range(env.max_episode_steps):  # noqa: B007 (t is the episode's length after the loop)
            obs, reward, terminated, truncated, info = env.step(expert.act(obs, info))
            if terminated or truncated:
                break
        lengths.append(t + 1)
        solved += int(terminated)
    wall, cpu = _since(start)
    print(
        f"expert:   {episodes / wall:8.2f} episodes/s wall, {cpu / episodes:.2f} s CPU per episode, "
        f"{sum(lengths) / cpu:.0f} steps/s CPU; solved {solved}/{episodes}; "
        f"steps per episode mean {np.mean(lengths):.0f}, min {min(lengths)}, max {max(lengths)}"
    )
    env.close()


def plan_reset(resets: int) -> None:
    env = BlindColorMatchingEnv(mode="plan")
    start = _clock()
    for seed in range(resets):
        env.reset(seed=seed)
    new_wall, new_cpu = _since(start)
    start = _clock()
    for seed in range(resets):
        env.reset(seed=seed)
    hit_wall, hit_cpu = _since(start)
    print(
        f"plan reset: new {new_wall / resets:.2f} s wall / {new_cpu / resets:.2f} s CPU; "
        f"cached {1e3 * hit_wall / resets:.0f} ms wall / {1e3 * hit_cpu / resets:.0f} ms CPU"
    )
    env.close()


def soft_reset(repeats: int) -> None:
    env = BlindColorMatchingEnv(mode="explore")
    env.reset(seed=0)
    layout = env._layout
    scene = env._scene
    start = _clock()
    for _ in range(repeats):
        scene.set_layout(layout)
    soft = _since(start)[1] / repeats
    start = _clock()
    hard_repeats = max(repeats // 50, 3)
    for _ in range(hard_repeats):
        fresh = Scene()  # what a hard reset costs: a world with plane, robot and shapes loaded again
        fresh.set_layout(layout)
        fresh.close()
    hard = _since(start)[1] / hard_repeats
    print(f"reset: soft {1e3 * soft:.2f} ms CPU; a new client with the world loaded {1e3 * hard:.1f} ms CPU")
    env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=8, help="expert episodes to time")
    parser.add_argument("--steps", type=int, default=3000, help="env steps to time")
    args = parser.parse_args()
    step_rate(args.steps)
    pybullet_share(args.steps)
    expert_rate(args.episodes)
    plan_reset(max(args.episodes // 4, 2))
    soft_reset(500)


if __name__ == "__main__":
    main()
