"""The one URDF must load in both Pinocchio and pybullet with the structure the other layers rely on."""
import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from kinematics.dual_arm import DualArm

ARM_JOINTS = [f"joint_{i}" for i in range(1, 8)]


@pytest.fixture(scope="module")
def urdf_path():
    return str(DualArm().urdf_path)


def test_loads_in_pinocchio_with_seven_arm_joints_and_two_fingers(urdf_path):
    model = pin.buildModelFromUrdf(urdf_path)
    assert list(model.names)[1:] == ARM_JOINTS + ["left_finger_joint", "right_finger_joint"]
    assert model.nq == model.nv == 9
    for frame in ("base_link", "bracelet_link", "end_effector_link", "left_finger_link",
                  "right_finger_link", "tool_frame"):
        assert model.existFrame(frame), frame
    geom = pin.buildGeomFromUrdf(model, urdf_path, pin.GeometryType.COLLISION)
    assert geom.ngeoms == 11  # 8 arm links, gripper body, two pads


def test_loads_in_pybullet_with_masses_and_prismatic_fingers(urdf_path):
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(urdf_path, useFixedBase=True, physicsClientId=client)
        info = {pb.getJointInfo(body, i, physicsClientId=client)[1].decode(): i
                for i in range(pb.getNumJoints(body, physicsClientId=client))}
        for name in ARM_JOINTS:
            assert pb.getJointInfo(body, info[name], physicsClientId=client)[2] == pb.JOINT_REVOLUTE
        for name in ("left_finger_joint", "right_finger_joint"):
            j = pb.getJointInfo(body, info[name], physicsClientId=client)
            assert j[2] == pb.JOINT_PRISMATIC
            assert j[8] == pytest.approx(0.0) and j[9] == pytest.approx(0.042)
            assert j[12].decode() == name.replace("joint", "link")
        # a fixed base reports mass 0 by design, so only the moving links are checked
        for i in range(pb.getNumJoints(body, physicsClientId=client)):
            assert pb.getDynamicsInfo(body, i, physicsClientId=client)[0] > 0.0
        # pybullet's tool_frame link agrees with Pinocchio's FK (position and orientation)
        arm = DualArm()
        rng = np.random.default_rng(0)
        for q in [arm.q_home_rad[:7]] + [rng.uniform(-2.0, 2.0, 7) for _ in range(10)]:
            for name, qi in zip(ARM_JOINTS, q):
                pb.resetJointState(body, info[name], qi, physicsClientId=client)
            tool = pb.getLinkState(body, info["tool_frame_joint"], computeForwardKinematics=True,
                                   physicsClientId=client)
            expected = arm.fk_base(q)
            np.testing.assert_allclose(tool[4], expected.translation, atol=1e-6)
            rot = np.array(pb.getMatrixFromQuaternion(tool[5])).reshape(3, 3)
            np.testing.assert_allclose(rot, expected.rotation, atol=1e-6)
    finally:
        pb.disconnect(client)


def test_closing_fingers_brings_pads_together(urdf_path):
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(urdf_path, useFixedBase=True, physicsClientId=client)
        idx = {pb.getJointInfo(body, i, physicsClientId=client)[1].decode(): i
               for i in range(pb.getNumJoints(body, physicsClientId=client))}

        def gap():
            a = pb.getLinkState(body, idx["left_finger_joint"], computeForwardKinematics=True,
                                physicsClientId=client)[4]
            b = pb.getLinkState(body, idx["right_finger_joint"], computeForwardKinematics=True,
                                physicsClientId=client)[4]
            return np.linalg.norm(np.subtract(a, b)) - 0.00635  # pad thickness

        assert gap() == pytest.approx(0.086, abs=1e-4)
        for name in ("left_finger_joint", "right_finger_joint"):
            pb.resetJointState(body, idx[name], 0.042, physicsClientId=client)
        assert gap() == pytest.approx(0.002, abs=1e-4)
    finally:
        pb.disconnect(client)
