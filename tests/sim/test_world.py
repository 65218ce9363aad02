import dataclasses

import numpy as np
import pybullet as p
import pytest

from kinematics.errors import ConfigError, FabricFoldError, TrajectoryRefused
from skills.backend import GraspReport, RobotBackend
from sim.errors import BusyError, SimError, UnknownName
from sim.scripted import ScriptedArms
from sim.world import GraspResult, stability_problem


class LinearPath:
    """Straight joint-space interpolation (a stand-in for a Ruckig trajectory)."""

    def __init__(self, q0, q1, duration_s):
        self.q0, self.q1, self.duration_s = np.asarray(q0, float), np.asarray(q1, float), duration_s

    def positions_at(self, t_s):
        s = min(max(t_s / self.duration_s, 0.0), 1.0)
        return self.q0 + (self.q1 - self.q0) * s


@pytest.fixture()
def world(towel_world):
    w = towel_world
    w.stop()
    for arm in ("left", "right"):
        w.open_gripper(arm)
    w.set_joint_positions_rad(w.dual_arm.q_home_rad)
    w.set_cloth_state(w.flat_nodes_m())
    w.settle(1.0)
    return w


def test_is_a_robot_backend_and_grasp_result_matches_report(world):
    assert isinstance(world, RobotBackend)
    assert [f.name for f in dataclasses.fields(GraspResult)] == [f.name for f in dataclasses.fields(GraspReport)]
    assert world.control_period_s == pytest.approx(1 / 30, rel=0.05)


def test_arms_load_from_the_urdf_at_dual_arm_base_poses(world):
    da = world.dual_arm
    for arm in ("left", "right"):
        body, c = world.arms.body[arm], world.client
        com_pos, com_quat = p.getBasePositionAndOrientation(body, physicsClientId=c)
        # pybullet reports the base's inertial frame; undo the URDF's inertial offset.
        inertial_pos, inertial_quat = p.getDynamicsInfo(body, -1, physicsClientId=c)[3:5]
        inv_pos, inv_quat = p.invertTransform(inertial_pos, inertial_quat)
        pos, quat = p.multiplyTransforms(com_pos, com_quat, inv_pos, inv_quat)
        np.testing.assert_allclose(pos, da.base_pose(arm).position_m, atol=1e-9)
        rot = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
        np.testing.assert_allclose(rot, da.base_pose(arm).rotation, atol=1e-6)
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = rng.uniform(da.q_lower_rad * 0.5, da.q_upper_rad * 0.5)
        world.set_joint_positions_rad(q)
        np.testing.assert_allclose(world.joint_positions_rad(), q, atol=1e-9)
        for arm in ("left", "right"):
            fk = da.fk(arm, q[da.arm_slice(arm)]).position_m
            np.testing.assert_allclose(world.tool_position_m(arm), fk, atol=1e-4)


def test_execute_follows_the_path_and_kinematic_stepping_skips_physics_at_rest(world):
    q0 = world.joint_positions_rad()
    q1 = q0 + 0.2
    t0, steps0 = world.time_s(), world.n_physics_steps
    world.execute(LinearPath(q0, q1, 0.5))
    assert world.busy
    mid = None
    while world.step():
        if mid is None and world.time_s() - t0 >= 0.25:
            mid = (world.time_s() - t0, world.joint_positions_rad())
    np.testing.assert_allclose(world.joint_positions_rad(), q1, atol=1e-6)
    np.testing.assert_allclose(mid[1], q0 + 0.2 * mid[0] / 0.5, atol=1e-6)
    assert world.time_s() - t0 == pytest.approx(0.5, abs=world.control_period_s)
    assert world.n_physics_steps == steps0, "nothing grasped and cloth resting: no physics needed"


def test_execute_refuses_bad_trajectories(world):
    q = world.joint_positions_rad()
    with pytest.raises(TrajectoryRefused, match="away from the current joints"):
        world.execute(LinearPath(q + 0.5, q, 1.0))
    with pytest.raises(ConfigError):
        world.execute(LinearPath(q[:7], q[:7], 1.0))
    with pytest.raises(ConfigError):
        world.execute(object())
    world.execute(LinearPath(q, q, 1.0))
    with pytest.raises(BusyError):
        world.hold(1.0)
    world.stop()
    assert not world.busy


def test_hold_until_settled_ends_early_and_fixed_hold_lasts(world):
    t0 = world.time_s()
    world.hold(2.0, until_settled=True)
    while world.step():
        pass
    assert world.time_s() - t0 < 0.3
    t0 = world.time_s()
    world.hold(0.5, until_settled=False)
    while world.step():
        pass
    assert world.time_s() - t0 == pytest.approx(0.5, abs=world.control_period_s)
    with pytest.raises(ConfigError):
        world.hold(float("nan"))
    with pytest.raises(ConfigError):
        world.hold("long")


def _put_tool_at(world, arm, point):
    arms = ScriptedArms(world)
    q = world.joint_positions_rad().copy()
    q[world.dual_arm.arm_slice(arm)] = arms.solve(arm, point)
    world.set_joint_positions_rad(q)


def test_close_gripper_away_from_cloth_catches_nothing(world):
    _put_tool_at(world, "right", [0.3, 0.0, 0.2])
    rep = world.close_gripper("right")
    assert rep == GraspResult("right", False, 0)
    assert not world.is_holding("right")
    world.open_gripper("right")
    with pytest.raises(UnknownName):
        world.close_gripper("middle")


def test_close_gripper_on_cloth_anchors_a_patch_and_open_releases(world):
    corner = world.keypoint_positions_m()["corner3"]
    _put_tool_at(world, "right", corner + [0, 0, 0.004])
    rep = world.close_gripper("right")
    assert rep.caught_cloth and rep.n_cloth_nodes >= 3
    assert world.is_holding("right") and world.garment.keypoints["corner3"] in world.held_nodes("right")
    steps0 = world.n_physics_steps
    world.hold(0.2, until_settled=False)
    while world.step():
        pass
    assert world.n_physics_steps > steps0, "holding cloth: physics must run"
    with pytest.raises(SimError):
        world.set_cloth_state(world.flat_nodes_m())
    world.open_gripper("right")
    assert not world.is_holding("right") and world.held_nodes("right") == ()


def test_set_cloth_state_validates_shape(world):
    with pytest.raises(ConfigError):
        world.set_cloth_state(np.zeros((3, 3)))
    with pytest.raises(ConfigError):
        world.set_cloth_state(np.full_like(world.flat_nodes_m(), np.nan))


def test_errors_are_fabricfold_errors():
    assert issubclass(SimError, FabricFoldError) and issubclass(UnknownName, ConfigError)


def test_stability_problem_flags_nan_far_and_sunk_nodes():
    ok = np.zeros((4, 3))
    assert stability_problem(ok) == ""
    assert "explosion" in stability_problem(np.full((4, 3), np.nan))
    assert "explosion" in stability_problem(np.array([[0, 0, 0], [5.0, 0, 0]]))
    assert "fall-through" in stability_problem(np.array([[0, 0, 0], [0.1, 0, -0.2]]))


def test_stability_problem_flags_cloth_fallen_beside_the_table_but_not_an_overhang():
    beside = np.array([[1.2, 0.0, z] for z in (-0.5, -0.6, -0.7, 0.0)])
    assert "fell off the table" in stability_problem(beside, table_half_extent_m=(1.0, 0.8))
    # A third of the cloth hanging over the table's edge is not a failure.
    overhang = np.array([[0.9, 0.0, 0.0], [0.95, 0.0, 0.0], [1.1, 0.0, -0.3]])
    assert stability_problem(overhang, table_half_extent_m=(1.0, 0.8)) == ""


@pytest.mark.slow
def test_grasp_lift_place_moves_the_grasped_node_within_3cm(world):
    arms = ScriptedArms(world)
    node = world.garment.keypoints["corner3"]
    start = world.cloth_nodes_m()[node]
    target = np.array([0.05, -0.05, 0.0])
    arms.move({"right": start + [0, 0, 0.08]})
    arms.move({"right": start + [0, 0, 0.003]})
    assert world.close_gripper("right").caught_cloth
    arms.move({"right": start + [0, 0, 0.15]})
    assert world.cloth_nodes_m()[node][2] > 0.12, "the grasped corner did not come up with the gripper"
    arms.move({"right": target + [0, 0, 0.15]})
    arms.move({"right": target + [0, 0, 0.02]})
    world.open_gripper("right")
    world.settle(3.0)
    final = world.cloth_nodes_m()[node]
    assert np.linalg.norm(final[:2] - target[:2]) < 0.03
    assert final[2] < 0.03
    assert stability_problem(world.cloth_nodes_m()) == ""


def test_a_motion_that_began_with_physics_keeps_it_when_the_cloth_comes_to_rest(world):
    """The cloth, dropped from 3 cm, comes to rest while the arms move. Kinematic stepping taking
    over then would set the joints, which track the trajectory a little behind under physics,
    onto it in one control period: through the motion monitor that read above the acceleration
    limit. The motion keeps physics to its end, and the monitor sees no violation."""
    from kinematics.trajectory import JointLimits, TrajectoryPlanner
    from skills.monitor import MonitorConfig, MonitoredBackend

    da = world.dual_arm
    world.set_cloth_state(world.flat_nodes_m() + np.array([0.0, 0.0, 0.03]))
    assert not world.cloth_settled
    limits = JointLimits.gen3_urdf()
    monitor = MonitoredBackend(world, da, limits=limits, config=MonitorConfig(mode="record"))
    q0 = world.joint_positions_rad()
    q1 = q0.copy()
    q1[[1, 3, 8, 10]] += 0.6
    traj = TrajectoryPlanner(da, limits=limits).plan(q0, q1)
    monitor.execute(traj)
    settled_at, steps_after_rest, last_steps = None, 0, world.n_physics_steps
    while monitor.step():
        if settled_at is None and world.cloth_settled:
            settled_at = world.time_s()
        elif settled_at is not None:
            steps_after_rest += world.n_physics_steps - last_steps
        last_steps = world.n_physics_steps
    assert settled_at is not None, "the cloth should come to rest before the motion ends"
    assert steps_after_rest > 0, "the motion should have kept physics after the cloth came to rest"
    assert monitor.violations == [], monitor.summary()
    np.testing.assert_allclose(world.joint_positions_rad(), q1, atol=0.02)
