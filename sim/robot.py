"""The Franka Panda: a low-poly copy of pybullet_data's URDF, CALVIN's neutral pose, IK control.

The stock Panda's visual meshes cost about 19 ms per rendered frame on the CPU renderer; the
copy written here uses the collision meshes as visual meshes, which triples the frame rate
(MACHINE_NOTES.md). The TCP is the grasp-target link between the fingertips.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.cache import atomic_write_text, cache_dir

NEUTRAL_JOINTS = np.array([-1.21779, 1.03988, 2.11978, -2.34205, -0.87016, 1.64119, 0.55345])
BASE_POSITION = (-0.34, -0.46, 0.24)
ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = (9, 10)
TCP_LINK = 11
HAND_LINK = 8
FINGER_OPEN = 0.04  # per finger, m
ARM_FORCE = 200.0
ARM_MAX_VELOCITY = 2.0
FINGER_FORCE_OPEN = 2.0 * 10  # CALVIN opens with force 2; ours is a little stronger so it opens reliably
FINGER_FORCE_CLOSE = 100.0  # N; holds a 1 kg block through fast moves (40 N let it slip)

# Absolute-action workspace (world frame, m): a TCP target outside is rejected.
WORKSPACE_LOW = np.array([-0.75, -0.75, 0.20])
WORKSPACE_HIGH = np.array([0.75, 0.55, 1.10])

_LINK_COLORS = {"panda_hand": "0.15 0.15 0.15 1", "panda_leftfinger": "0.25 0.25 0.25 1",
                "panda_rightfinger": "0.25 0.25 0.25 1", "panda_link7": "0.3 0.3 0.3 1"}


def low_poly_urdf() -> Path:
    """Write (once) and return a copy of pybullet_data's Panda whose visuals are its collision meshes."""
    import pybullet_data

    src_dir = Path(pybullet_data.getDataPath()) / "franka_panda"
    src = (src_dir / "panda.urdf").read_text()
    text = src.replace("package://meshes/visual/", "package://meshes/collision/")
    text = text.replace("package://meshes/", str(src_dir / "meshes") + "/")
    # Uniform materials instead of the .mtl files of the high-poly meshes.
    def recolor(match: re.Match) -> str:
        body = match.group(0)
        name = match.group(1)
        rgba = _LINK_COLORS.get(name, "0.92 0.92 0.92 1")
        return re.sub(r"<visual>(.*?)</visual>",
                      lambda v: "<visual>" + re.sub(r"<material[^>]*/>|<material.*?</material>",
                                                    f'<material name="{name}_m"><color rgba="{rgba}"/></material>',
                                                    v.group(1), flags=re.S) + "</visual>",
                      body, flags=re.S)
    text = re.sub(r'<link name="([^"]+)">.*?</link>', recolor, text, flags=re.S)
    out = cache_dir() / "assets" / f"panda_lowpoly_{hashlib.sha1(text.encode()).hexdigest()[:10]}.urdf"
    if not out.exists():
        atomic_write_text(out, text)
    return out


@dataclass
class ArmCommand:
    """A TCP target the robot is driven towards."""

    position: np.ndarray
    orientation: np.ndarray  # quaternion xyzw
    gripper_open: bool


class Panda:
    """Loads the Panda into a bullet client and drives it by IK."""

    def __init__(self, client) -> None:
        self.p = client
        flags = client.URDF_ENABLE_CACHED_GRAPHICS_SHAPES
        self.uid = client.loadURDF(str(low_poly_urdf()), BASE_POSITION, useFixedBase=True, flags=flags)
        info = [client.getJointInfo(self.uid, j) for j in ARM_JOINTS]
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])
        self.ranges = self.upper - self.lower
        for j in FINGER_JOINTS:
            client.changeDynamics(self.uid, j, lateralFriction=1.0, spinningFriction=0.01, frictionAnchor=True)
        # Constrain the fingers to move symmetrically (the URDF mimic tag is ignored by PyBullet).
        c = client.createConstraint(self.uid, FINGER_JOINTS[0], self.uid, FINGER_JOINTS[1],
                                    jointType=client.JOINT_GEAR, jointAxis=[1, 0, 0],
                                    parentFramePosition=[0, 0, 0], childFramePosition=[0, 0, 0])
        client.changeConstraint(c, gearRatio=-1, erp=0.1, maxForce=50)
        self.gripper_action = 1.0
        self.reset(NEUTRAL_JOINTS, FINGER_OPEN * 2, 1.0)

    # ----------------------------------------------------------------- state
    def reset(self, arm_joints: np.ndarray, gripper_width: float, gripper_action: float) -> None:
        for j, q in zip(ARM_JOINTS, arm_joints):
            self.p.resetJointState(self.uid, j, float(q))
        half = float(np.clip(gripper_width / 2.0, 0.0, FINGER_OPEN))
        for j in FINGER_JOINTS:
            self.p.resetJointState(self.uid, j, half)
        self.gripper_action = 1.0 if gripper_action > 0 else -1.0
        self.hold_joints(np.asarray(arm_joints, dtype=float))
        self._drive_gripper()

    def hold_joints(self, targets: np.ndarray) -> None:
        for j, q in zip(ARM_JOINTS, targets):
            self.p.setJointMotorControl2(self.uid, j, self.p.POSITION_CONTROL, targetPosition=float(q),
                                         force=ARM_FORCE, maxVelocity=ARM_MAX_VELOCITY, positionGain=0.5)

    def arm_joints(self) -> np.ndarray:
        return np.array([s[0] for s in self.p.getJointStates(self.uid, ARM_JOINTS)])

    def gripper_width(self) -> float:
        return float(sum(s[0] for s in self.p.getJointStates(self.uid, FINGER_JOINTS)))

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """TCP position and quaternion (xyzw) in the world frame."""
        s = self.p.getLinkState(self.uid, TCP_LINK, computeForwardKinematics=True)
        return np.array(s[4]), np.array(s[5])

    def hand_pose(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.p.getLinkState(self.uid, HAND_LINK, computeForwardKinematics=True)
        return np.array(s[4]), np.array(s[5])

    # --------------------------------------------------------------- control
    def command(self, cmd: ArmCommand) -> None:
        """Set motor targets for one control step: IK to the TCP target, gripper open or closed."""
        q = self.p.calculateInverseKinematics(
            self.uid, TCP_LINK, cmd.position.tolist(), cmd.orientation.tolist(),
            lowerLimits=self.lower.tolist() + [0.0, 0.0, 0.0, 0.0, 0.0],
            upperLimits=self.upper.tolist() + [0.0, 0.0, 0.0, 0.04, 0.04],
            jointRanges=self.ranges.tolist() + [0.0, 0.0, 0.0, 0.04, 0.04],
            restPoses=NEUTRAL_JOINTS.tolist() + [0.0, 0.0, 0.0, 0.04, 0.04],
            maxNumIterations=50, residualThreshold=1e-4)
        self.hold_joints(np.asarray(q[:7]))
        self.gripper_action = 1.0 if cmd.gripper_open else -1.0
        self._drive_gripper()

    def _drive_gripper(self) -> None:
        is_open = self.gripper_action > 0
        target = FINGER_OPEN if is_open else 0.0
        force = FINGER_FORCE_OPEN if is_open else FINGER_FORCE_CLOSE
        for j in FINGER_JOINTS:
            self.p.setJointMotorControl2(self.uid, j, self.p.POSITION_CONTROL, targetPosition=target,
                                         force=force, maxVelocity=0.2 if is_open else 0.5)
