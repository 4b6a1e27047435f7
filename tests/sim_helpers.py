"""Helpers that build simulator states for tests by setting joints and block poses directly."""

from __future__ import annotations

import numpy as np

from sim import state as S
from sim.desk import DRAWER_FLOOR_Z, DRAWER_ORIGIN, SHELF_TOP_Z, SHELF_Y, TABLE_TOP_Z
from sim.robot import NEUTRAL_JOINTS, TCP_LINK

AWAY = np.array([0.45, 0.45, 1.2])  # where blocks not in a test are parked (on nothing)


def table_pose(world, color: str, x: float, y: float = -0.12, yaw: float = 0.0) -> list[float]:
    return [x, y, TABLE_TOP_Z + world.scene.block_extent(color)[2] / 2 + 1e-4, 0.0, 0.0, yaw]


def slider_pose(world, color: str, side: str = "left") -> list[float]:
    x = world.scene.slider_compartments()[0 if side == "left" else 1]
    return [x, SHELF_Y, SHELF_TOP_Z + world.scene.block_extent(color)[2] / 2 + 1e-4, 0.0, 0.0, np.pi / 2]


def drawer_pose(world, color: str, drawer_q: float) -> list[float]:
    y = DRAWER_ORIGIN[0] - drawer_q - 0.07
    return [world.scene.drawer_x, y, DRAWER_FLOOR_Z + world.scene.block_extent(color)[2] / 2 + 1e-4, 0, 0, np.pi / 2]


def base_scene_obs(world) -> np.ndarray:
    """Red and blue apart on the table, pink in the left compartment, doors closed, lights off."""
    obs = np.zeros(S.SCENE_OBS_DIM)
    obs[S.block_slice("red")] = table_pose(world, "red", 0.05)
    obs[S.block_slice("blue")] = table_pose(world, "blue", 0.25)
    obs[S.block_slice("pink")] = slider_pose(world, "pink", "left")
    return obs


def robot_obs_at(world, pos, yaw: float = 0.0, width: float = 0.08) -> np.ndarray:
    """robot_obs with the TCP at ``pos`` pointing down (joints from IK), gripper ``width``."""
    p, uid = world.p, world.robot.uid
    quat = p.getQuaternionFromEuler([np.pi, 0.0, yaw])
    for j, q in enumerate(NEUTRAL_JOINTS):
        p.resetJointState(uid, j, q)
    for _ in range(20):  # refine IK from the current joints
        q = p.calculateInverseKinematics(uid, TCP_LINK, list(pos), quat, maxNumIterations=200, residualThreshold=1e-6)
        for j in range(7):
            p.resetJointState(uid, j, q[j])
    obs = world.neutral_robot_obs.copy()
    obs[S.ARM_JOINTS] = q[:7]
    obs[S.GRIPPER_WIDTH] = width
    obs[S.GRIPPER_ACTION] = 1.0 if width > 0.07 else -1.0
    return obs


def snapshot(world, scene_obs, robot_obs=None):
    """Set the world to (robot_obs or neutral, scene_obs) and return the oracle's WorldState."""
    world.set_state(world.neutral_robot_obs if robot_obs is None else robot_obs, scene_obs)
    return world.snapshot()


def held(world, scene_obs, color: str, pos) -> tuple[np.ndarray, np.ndarray]:
    """(robot_obs, scene_obs) with ``color`` held between the fingers at ``pos``."""
    width = world.scene.block_extent(color)[1] - 0.001
    robot = robot_obs_at(world, pos, yaw=0.0, width=width)
    obs = scene_obs.copy()
    # TCP yaw 0 pointing down: fingers close along world y, so the block's short side is along y
    obs[S.block_slice(color)] = [pos[0], pos[1], pos[2], 0.0, 0.0, 0.0]
    return robot, obs
