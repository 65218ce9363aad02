import numpy as np
import pytest

from kinematics.errors import ConfigError, UnreachablePose
from kinematics.pose import Pose
from kinematics.trajectory import JointLimits
from skills.motion import MotionPlanner
from skills.tool_lines import min_jerk_duration_s, tool_lines
from skills_testkit import LinearPlanner, PassClearance


@pytest.fixture(scope="module")
def motion(dual_arm, ik):
    return MotionPlanner(dual_arm, ik, LinearPlanner(), PassClearance())


def _start(motion, dual_arm):
    rot = {a: dual_arm.grasp_rotation(a, 0.0) for a in ("left", "right")}
    targets = {"left": Pose([-0.25, 0.0, 0.3], rot["left"]), "right": Pose([0.25, 0.0, 0.3], rot["right"])}
    return motion.solve(targets, dual_arm.q_retract_rad), rot


def test_lines_are_straight_end_on_target_and_respect_joint_limits(motion, dual_arm):
    q0, rot = _start(motion, dual_arm)
    goals = [{"left": Pose([-0.25, 0.25, 0.3], rot["left"]), "right": Pose([0.25, 0.25, 0.3], rot["right"])},
             {"left": Pose([-0.25, -0.1, 0.1], rot["left"]), "right": Pose([0.25, -0.1, 0.1], rot["right"])}]
    vel, acc, _ = JointLimits.moveit_hard().as_arrays14()
    path = tool_lines(motion, q0, goals, vel, acc, knot_spacing_m=0.03)
    assert np.allclose(path.positions_at(0.0), q0)
    ts = np.linspace(0, path.duration_s, 400)
    qs = np.array([path.positions_at(t) for t in ts])
    end = dual_arm.fk("left", qs[-1][:7]).position_m
    assert np.allclose(end, [-0.25, -0.1, 0.1], atol=2e-3)
    # straight: during the second line the left tool stays on the segment from its start to its goal
    t1 = path.parts[0].duration_s
    a, b = np.array([-0.25, 0.25, 0.3]), np.array([-0.25, -0.1, 0.1])
    for t in np.linspace(t1, path.duration_s, 50):
        p = dual_arm.fk("left", path.positions_at(t)[:7]).position_m
        along = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
        assert np.linalg.norm(p - (a + along * (b - a))) < 0.005
    qd = np.diff(qs, axis=0) / np.diff(ts)[:, None]
    assert np.all(np.abs(qd) <= vel * 1.02)
    qdd = np.diff(qd, axis=0) / np.diff(ts)[1:, None]
    assert np.all(np.abs(qdd) <= acc * 1.05)


def test_duration_is_the_shortest_within_the_velocity_limit(motion, dual_arm):
    q0, rot = _start(motion, dual_arm)
    vel, acc, _ = JointLimits.moveit_hard().as_arrays14()
    path = tool_lines(motion, q0, [{"left": Pose([-0.25, 0.3, 0.3], rot["left"])}], vel, acc).parts[0]
    ts = np.linspace(0, path.duration_s, 2000)
    qd = np.abs(np.diff([path.positions_at(t) for t in ts], axis=0)) / (ts[1] - ts[0])
    # a min-jerk profile bounded on its peak speed should use most of the limit somewhere
    assert np.max(qd / vel) > 0.6
    assert min_jerk_duration_s(path.path, vel / 2, acc * 1e3) == pytest.approx(2 * min_jerk_duration_s(path.path, vel, acc * 1e3))


def test_unreachable_line_point_and_bad_arguments(motion, dual_arm):
    q0, rot = _start(motion, dual_arm)
    vel, acc, _ = JointLimits.moveit_hard().as_arrays14()
    with pytest.raises(UnreachablePose):
        tool_lines(motion, q0, [{"left": Pose([0.6, 0.0, 0.05], rot["left"])}], vel, acc)
    with pytest.raises(ConfigError):
        tool_lines(motion, q0, [], vel, acc, knot_spacing_m=0.0)
