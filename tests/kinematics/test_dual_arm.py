import numpy as np
import pytest

from kinematics.dual_arm import DualArm, DualArmConfig, ArmMount
from kinematics.errors import ConfigError, FabricFoldError


@pytest.fixture(scope="module")
def arm():
    return DualArm()


def test_model_is_seven_dof_with_fingers_locked(arm):
    assert arm.model.nq == arm.model.nv == 7
    assert arm.q_home_rad.shape == arm.q_lower_rad.shape == arm.q_upper_rad.shape == (14,)
    assert arm.arm_slice("left") == slice(0, 7) and arm.arm_slice("right") == slice(7, 14)


def test_fk_published_zero_pose(arm):
    ee = arm.fk_base(np.zeros(7), "end_effector_link").translation
    np.testing.assert_allclose(ee, [0.0, -0.0249, 1.187], atol=2e-3)


def test_fk_published_home_pose(arm):
    ee = arm.fk_base(arm.q_home_rad[:7], "end_effector_link").translation
    np.testing.assert_allclose(ee, [0.456, 0.001, 0.434], atol=2e-3)


def test_tool_frame_is_120mm_along_end_effector_z(arm):
    q = np.random.default_rng(0).uniform(-1, 1, 7)
    ee = arm.fk("left", q, "end_effector_link")
    tool = arm.fk("left", q)
    np.testing.assert_allclose(tool.position_m - ee.position_m, 0.120 * ee.rotation[:, 2], atol=1e-9)


def test_world_fk_applies_base_mounts(arm):
    q = arm.q_home_rad[:7]
    local = arm.fk_base(q).translation
    np.testing.assert_allclose(arm.fk("left", q).position_m, local + [-0.6, 0, 0], atol=1e-9)
    # right arm faces -x: its base x axis is world -x
    np.testing.assert_allclose(arm.fk("right", q).position_m, [0.6 - local[0], -local[1], local[2]], atol=1e-9)


def test_grasp_rotation_points_down_and_obeys_wrist_constraint(arm):
    for a in arm.ARMS:
        r = arm.grasp_rotation(a)
        np.testing.assert_allclose(r[:, 2], [0, 0, -1], atol=1e-12)
        base = arm.base_pose(a).rotation
        r_base = base.T @ r
        # tool x (closing direction) is the base x turned by the wrist yaw: +90 deg left, -90 deg right
        expected = np.pi / 2 if a == "left" else -np.pi / 2
        assert np.arctan2(r_base[1, 0], r_base[0, 0]) == pytest.approx(expected)


def test_grasp_rotation_phi_tilts_about_base_y(arm):
    phi = 0.3
    for a in arm.ARMS:
        r_base = arm.base_pose(a).rotation.T @ arm.grasp_rotation(a, phi_rad=phi)
        np.testing.assert_allclose(r_base[:, 2], [-np.sin(phi), 0, -np.cos(phi)], atol=1e-12)


def test_bad_input_raises_fabricfold_errors(arm):
    with pytest.raises(ConfigError, match="unknown arm"):
        arm.fk("middle", np.zeros(7))
    with pytest.raises(ConfigError, match="shape"):
        arm.fk("left", np.zeros(6))
    with pytest.raises(ConfigError, match="finite"):
        arm.fk("left", np.full(7, np.nan))
    with pytest.raises(ConfigError, match="finite"):
        arm.grasp_rotation("left", phi_rad=np.inf)
    with pytest.raises(ConfigError, match="URDF not found"):
        DualArmConfig(urdf_path="/nonexistent.urdf")
    with pytest.raises(FabricFoldError, match="mount name"):
        ArmMount("centre", (0, 0, 0))


def test_custom_layout_moves_bases():
    arm = DualArm(DualArmConfig(left=ArmMount("left", (-0.5, 0.1, 0.05), 0.2)))
    np.testing.assert_allclose(arm.base_pose("left").position_m, [-0.5, 0.1, 0.05])
