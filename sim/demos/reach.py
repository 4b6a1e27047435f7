"""Can the Panda put its TCP there, pointing down at that yaw? IK in a private, robot-only client."""

from __future__ import annotations

import numpy as np

from sim.robot import BASE_POSITION, NEUTRAL_JOINTS, TCP_LINK, low_poly_urdf


class ReachChecker:
    def __init__(self) -> None:
        from sim.bullet import new_client

        self.p = new_client()
        self.uid = self.p.loadURDF(str(low_poly_urdf()), BASE_POSITION, useFixedBase=True)
        info = [self.p.getJointInfo(self.uid, j) for j in range(7)]
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])

    def reachable(self, pos, yaw: float, start_joints=None, tol: float = 0.004, iterations: int = 8) -> bool:
        """True if IK (from ``start_joints``, default neutral) reaches ``pos`` within ``tol`` inside the joint limits."""  # noqa: E501
        p, uid = self.p, self.uid
        q = NEUTRAL_JOINTS if start_joints is None else np.asarray(start_joints)
        for j in range(7):
            p.resetJointState(uid, j, float(q[j]))
        quat = p.getQuaternionFromEuler([np.pi, 0.0, float(yaw)])
        lower = self.lower.tolist() + [0.0] * 5
        upper = self.upper.tolist() + [0.0, 0.0, 0.0, 0.04, 0.04]
        ranges = (self.upper - self.lower).tolist() + [0.0, 0.0, 0.0, 0.04, 0.04]
        for _ in range(iterations):
            sol = p.calculateInverseKinematics(uid, TCP_LINK, list(pos), quat, lowerLimits=lower, upperLimits=upper,
                                               jointRanges=ranges,
                                               restPoses=NEUTRAL_JOINTS.tolist() + [0, 0, 0, 0.04, 0.04],
                                               maxNumIterations=50, residualThreshold=1e-5)
            sol = np.clip(np.array(sol[:7]), self.lower, self.upper)
            for j in range(7):
                p.resetJointState(uid, j, float(sol[j]))
            state = p.getLinkState(uid, TCP_LINK, computeForwardKinematics=True)
            if np.linalg.norm(np.array(state[4]) - np.asarray(pos)) < tol:
                return True
        return False
