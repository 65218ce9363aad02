"""The two Gen3 arms in pybullet, loaded from the project's single URDF at ``DualArm.base_pose``.

Arms are driven two ways: kinematically (``resetJointState``, no physics) and with joint position
motors stepped with the physics. Arm links are filtered out of all collisions: the cloth touches
the arms only through grasp anchors (pressing fingers into cloth on a rigid table makes the
mass-spring cloth explode), and arm-arm/arm-table clearance is the planner's job.
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from kinematics.dual_arm import ARM_DOF, ARMS, DualArm
from sim.errors import SimError, UnknownName

ARM_JOINTS = tuple(f"joint_{i}" for i in range(1, ARM_DOF + 1))
FINGER_JOINTS = ("left_finger_joint", "right_finger_joint")
FINGER_LINK = "left_finger_link"
TOOL_LINK = "tool_frame"


def quat_from_matrix(r: np.ndarray) -> list[float]:
    """Rotation matrix -> pybullet quaternion (x, y, z, w)."""
    r = np.asarray(r, dtype=float)
    w = np.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = np.sqrt(max(0.0, 1.0 + r[0, 0] - r[1, 1] - r[2, 2])) / 2
    y = np.sqrt(max(0.0, 1.0 - r[0, 0] + r[1, 1] - r[2, 2])) / 2
    z = np.sqrt(max(0.0, 1.0 - r[0, 0] - r[1, 1] + r[2, 2])) / 2
    x = np.copysign(x, r[2, 1] - r[1, 2])
    y = np.copysign(y, r[0, 2] - r[2, 0])
    z = np.copysign(z, r[1, 0] - r[0, 1])
    return [float(x), float(y), float(z), float(w)]


class SimArms:
    """Both arms of one pybullet client: joint read/write, motors, grippers, link poses."""

    def __init__(self, client: int, dual_arm: DualArm):
        self.client = client
        self.dual_arm = dual_arm
        self.body = {}
        self._arm_joints = {}
        self._finger_joints = {}
        self._links = {}
        self._effort = {}
        self._finger_closed = {}
        for arm in ARMS:
            pose = dual_arm.base_pose(arm)
            body = p.loadURDF(str(dual_arm.urdf_path), basePosition=pose.position_m.tolist(),
                              baseOrientation=quat_from_matrix(pose.rotation), useFixedBase=True,
                              physicsClientId=client)
            self.body[arm] = body
            joints, links = {}, {}
            for j in range(p.getNumJoints(body, physicsClientId=client)):
                info = p.getJointInfo(body, j, physicsClientId=client)
                joints[info[1].decode()] = (j, info)
                links[info[12].decode()] = j
            missing = [n for n in ARM_JOINTS + FINGER_JOINTS if n not in joints]
            missing += [n for n in (FINGER_LINK, TOOL_LINK) if n not in links]
            if missing:
                raise SimError(f"URDF {dual_arm.urdf_path} lacks {missing}")
            self._arm_joints[arm] = [joints[n][0] for n in ARM_JOINTS]
            self._finger_joints[arm] = [joints[n][0] for n in FINGER_JOINTS]
            self._effort[arm] = [max(1.0, joints[n][1][10]) for n in ARM_JOINTS]
            self._finger_closed[arm] = [joints[n][1][9] for n in FINGER_JOINTS]
            self._links[arm] = links
            for link in range(-1, p.getNumJoints(body, physicsClientId=client)):
                p.setCollisionFilterGroupMask(body, link, 0, 0, physicsClientId=client)
        self.set_positions_rad(dual_arm.q_home_rad)
        for arm in ARMS:
            self.set_fingers(arm, closed=False)

    def check_arm(self, arm: str) -> str:
        if arm not in ARMS:
            raise UnknownName("arm", arm, ARMS)
        return arm

    def positions_rad(self) -> np.ndarray:
        q = []
        for arm in ARMS:
            states = p.getJointStates(self.body[arm], self._arm_joints[arm], physicsClientId=self.client)
            q += [s[0] for s in states]
        return np.array(q)

    def set_positions_rad(self, q14, velocities_rad_s=None) -> None:
        """Teleport both arms (and aim their motors at the same place so physics holds them)."""
        q = np.asarray(q14, dtype=float)
        dq = np.zeros(2 * ARM_DOF) if velocities_rad_s is None else np.asarray(velocities_rad_s, dtype=float)
        for arm in ARMS:
            s = self.dual_arm.arm_slice(arm)
            for j, qi, vi in zip(self._arm_joints[arm], q[s], dq[s]):
                p.resetJointState(self.body[arm], j, float(qi), float(vi), physicsClientId=self.client)
        self.drive(q, dq)

    def drive(self, q14, dq14=None) -> None:
        """Joint position motors toward ``q14`` (with feed-forward velocity), URDF effort limits."""
        q = np.asarray(q14, dtype=float)
        dq = np.zeros(2 * ARM_DOF) if dq14 is None else np.asarray(dq14, dtype=float)
        for arm in ARMS:
            s = self.dual_arm.arm_slice(arm)
            p.setJointMotorControlArray(self.body[arm], self._arm_joints[arm], p.POSITION_CONTROL,
                                        targetPositions=q[s].tolist(), targetVelocities=dq[s].tolist(),
                                        forces=self._effort[arm], positionGains=[0.5] * ARM_DOF,
                                        velocityGains=[1.0] * ARM_DOF, physicsClientId=self.client)

    def set_fingers(self, arm: str, closed: bool) -> None:
        """Fingers jump to open/closed: cloth is held by anchors, not by finger contact."""
        body = self.body[self.check_arm(arm)]
        for j, q_closed in zip(self._finger_joints[arm], self._finger_closed[arm]):
            q = q_closed if closed else 0.0
            p.resetJointState(body, j, q, 0.0, physicsClientId=self.client)
            p.setJointMotorControl2(body, j, p.POSITION_CONTROL, targetPosition=q, force=100.0,
                                    physicsClientId=self.client)

    def link_position_m(self, arm: str, link: str = TOOL_LINK) -> np.ndarray:
        body = self.body[self.check_arm(arm)]
        state = p.getLinkState(body, self._links[arm][link], computeForwardKinematics=True,
                               physicsClientId=self.client)
        return np.array(state[4])

    def link_index(self, arm: str, link: str) -> int:
        return self._links[self.check_arm(arm)][link]
