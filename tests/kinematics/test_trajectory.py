import numpy as np
import pytest

from kinematics.errors import ConfigError, TrajectoryRefused
from kinematics.pose import Pose
from kinematics.trajectory import CartesianConfig, JointLimits, JointTrajectory, TrajectoryPlanner

DT_S = 1e-3


@pytest.fixture()
def planner(dual_arm, ik):
    return TrajectoryPlanner(dual_arm, ik=ik)


def _grasp_q14(dual_arm, ik, left_xyz, right_xyz, seed=None):
    seed = dual_arm.q_home_rad if seed is None else seed
    q = []
    for arm, xyz in (("left", left_xyz), ("right", right_xyz)):
        r = ik.solve(arm, dual_arm.grasp_pose(arm, xyz), seed[dual_arm.arm_slice(arm)])
        assert r.success, r.reason
        q.append(r.q_rad)
    return np.concatenate(q)


def _dense(traj):
    ts = np.arange(0.0, traj.duration_s + DT_S, DT_S)
    samples = [traj.sample(t) for t in ts]
    return (ts, np.array([s.position_rad for s in samples]), np.array([s.velocity_rad_s for s in samples]),
            np.array([s.acceleration_rad_s2 for s in samples]))


def _assert_within_limits(dual_arm, traj, limits, jerk=True):
    v14, a14, j14 = limits.as_arrays14()
    _, q, v, a = _dense(traj)
    assert np.all(q >= dual_arm.q_lower_rad - 1e-9) and np.all(q <= dual_arm.q_upper_rad + 1e-9)
    assert np.all(np.abs(v) <= v14 * (1 + 1e-6))
    assert np.all(np.abs(a) <= a14 * (1 + 1e-6))
    if jerk:
        # finite differences of the sampled acceleration; 2 % slack for the differencing itself
        assert np.all(np.abs(np.diff(a, axis=0)) / DT_S <= j14 * 1.02)
    return q, v


def test_moveit_hard_limits_and_documented_jerk():
    lim = JointLimits.moveit_hard()
    assert lim.velocity_rad_s == (1.33,) * 4 + (1.16,) * 3
    assert lim.acceleration_rad_s2 == (4.94,) * 4 + (9.5,) * 3
    np.testing.assert_allclose(lim.jerk_rad_s3, np.array(lim.acceleration_rad_s2) * 10.0)
    assert JointLimits.moveit_hard(jerk_rad_s3=20.0).jerk_rad_s3 == (20.0,) * 7
    slow = lim.scaled(0.5)
    assert slow.velocity_rad_s[0] == pytest.approx(0.665)
    with pytest.raises(ConfigError, match="velocity_rad_s"):
        JointLimits((1.0,) * 6, (1.0,) * 7, (1.0,) * 7)
    with pytest.raises(ConfigError, match="scale"):
        lim.scaled(1.5)


def test_joint_plan_respects_limits_and_arms_finish_together(dual_arm, ik, planner):
    goal = _grasp_q14(dual_arm, ik, (-0.2, 0.15, 0.05), (0.25, -0.1, 0.05))
    traj = planner.plan(dual_arm.q_home_rad, goal)
    assert traj.dof == 14 and traj.duration_s > 0.5
    q, v = _assert_within_limits(dual_arm, traj, planner.limits)
    np.testing.assert_allclose(q[0], dual_arm.q_home_rad, atol=1e-12)
    np.testing.assert_allclose(traj.positions_at(traj.duration_s), goal, atol=1e-9)
    # each arm is still moving until (almost) the very end: they finish together
    for arm in dual_arm.ARMS:
        sl = dual_arm.arm_slice(arm)
        moving = np.flatnonzero(np.max(np.abs(v[:, sl]), axis=1) > 1e-6)
        assert traj.duration_s - moving[-1] * DT_S <= 2 * DT_S
    # Ruckig's position extrema (used for the limit check) match the sampled extrema
    lo, hi = traj.position_bounds_rad()
    np.testing.assert_allclose(lo, q.min(axis=0), atol=1e-5)
    np.testing.assert_allclose(hi, q.max(axis=0), atol=1e-5)


def test_sample_clamps_time_and_rejects_nan(dual_arm, planner):
    traj = planner.plan(dual_arm.q_home_rad, dual_arm.q_retract_rad)
    np.testing.assert_allclose(traj.positions_at(-1.0), dual_arm.q_home_rad)
    late = traj.sample(traj.duration_s + 5.0)
    np.testing.assert_allclose(late.position_rad, dual_arm.q_retract_rad, atol=1e-9)
    np.testing.assert_allclose(late.velocity_rad_s, 0.0, atol=1e-9)
    with pytest.raises(ConfigError, match="finite"):
        traj.sample(float("nan"))


def test_waypoints_chain_through_every_waypoint(dual_arm, ik, planner):
    mid = _grasp_q14(dual_arm, ik, (-0.25, 0.0, 0.2), (0.25, 0.0, 0.2))
    wps = [dual_arm.q_home_rad, mid, dual_arm.q_retract_rad]
    traj = planner.plan_waypoints(wps)
    assert len(traj.segments) == 2
    t_mid = traj.segments[0].duration_s
    np.testing.assert_allclose(traj.positions_at(t_mid), mid, atol=1e-9)
    np.testing.assert_allclose(traj.sample(t_mid).velocity_rad_s, 0.0, atol=1e-9)
    np.testing.assert_allclose(traj.positions_at(traj.duration_s), dual_arm.q_retract_rad, atol=1e-9)
    _assert_within_limits(dual_arm, traj, planner.limits)


def test_out_of_limit_goal_or_start_is_refused(dual_arm, planner):
    goal = dual_arm.q_home_rad.copy()
    goal[3] = 3.0  # left joint_4 limit is +-2.57
    with pytest.raises(TrajectoryRefused, match="left joint_4"):
        planner.plan(dual_arm.q_home_rad, goal)
    start = dual_arm.q_home_rad.copy()
    start[12] = -2.5  # right joint_6 limit is +-2.09
    with pytest.raises(TrajectoryRefused, match="right joint_6"):
        planner.plan(start, dual_arm.q_home_rad)
    with pytest.raises(ConfigError, match="shape"):
        planner.plan(np.zeros(7), np.zeros(7))
    with pytest.raises(ConfigError, match="finite"):
        planner.plan(np.full(14, np.nan), dual_arm.q_home_rad)


def test_check_limits_refuses_an_assembled_out_of_limit_trajectory(dual_arm, planner):
    bad = dual_arm.q_home_rad.copy()
    bad[1] = 2.5  # left joint_2 limit is +-2.24
    tail = JointTrajectory.hold(bad, 1.0)
    with pytest.raises(TrajectoryRefused, match="left joint_2"):
        planner.check_limits(tail)
    planner.check_limits(planner.plan(dual_arm.q_home_rad, dual_arm.q_retract_rad))


def test_concatenation_plays_back_to_back(dual_arm, ik, planner):
    down = _grasp_q14(dual_arm, ik, (-0.2, 0.1, 0.02), (0.2, -0.1, 0.02))
    approach = planner.plan(dual_arm.q_home_rad, down)
    lift = planner.plan_cartesian(down, {"left": dual_arm.grasp_pose("left", (-0.2, 0.1, 0.15))})
    pause = JointTrajectory.hold(lift.end_position_rad, 0.5)
    whole = approach.then(lift).then(pause)
    assert whole.duration_s == pytest.approx(approach.duration_s + lift.duration_s + 0.5)
    np.testing.assert_allclose(whole.positions_at(approach.duration_s), down, atol=1e-9)
    np.testing.assert_allclose(whole.positions_at(whole.duration_s), lift.end_position_rad)
    with pytest.raises(ConfigError, match="starts"):
        lift.then(approach)


def _line_deviation_m(dual_arm, traj, arm, p0, p1):
    _, q, _, _ = _dense(traj)
    pts = np.array([dual_arm.fk(arm, qq[dual_arm.arm_slice(arm)]).position_m for qq in q[::5]])
    d = p1 - p0
    s = np.clip((pts - p0) @ d / (d @ d), 0, 1)
    return np.max(np.linalg.norm(pts - (p0 + s[:, None] * d), axis=1))


def test_cartesian_lines_stay_straight_and_within_limits(dual_arm, ik, planner):
    q0 = _grasp_q14(dual_arm, ik, (-0.2, 0.1, 0.02), (0.25, -0.15, 0.02))
    goals = {"left": dual_arm.grasp_pose("left", (-0.1, 0.2, 0.10), phi_rad=0.2),
             "right": dual_arm.grasp_pose("right", (0.2, 0.1, 0.30))}
    starts = {arm: dual_arm.fk(arm, q0[dual_arm.arm_slice(arm)]) for arm in dual_arm.ARMS}
    traj = planner.plan_cartesian(q0, goals, max_speed_m_s=0.3)
    _assert_within_limits(dual_arm, traj, planner.limits)
    for arm in dual_arm.ARMS:
        dev = _line_deviation_m(dual_arm, traj, arm, starts[arm].position_m, goals[arm].position_m)
        assert dev < 0.005
        end = dual_arm.fk(arm, traj.end_position_rad[dual_arm.arm_slice(arm)])
        assert np.linalg.norm(end.position_m - goals[arm].position_m) <= 1e-3
    # tool speed cap: the longer (0.38 m) line cannot be done faster than at 0.3 m/s
    assert traj.duration_s >= 0.378 / 0.3


def test_cartesian_polyline_and_idle_arm(dual_arm, ik, planner):
    q0 = _grasp_q14(dual_arm, ik, (-0.2, 0.0, 0.02), (0.2, 0.0, 0.02))
    rot = dual_arm.grasp_rotation("right")
    pts = [(0.2, 0.0, 0.12), (0.1, 0.1, 0.12), (0.1, 0.1, 0.03)]
    traj = planner.plan_cartesian(q0, {"right": [Pose(p, rot) for p in pts]})
    assert len(traj.segments) == 3
    _, q, _, _ = _dense(traj)
    np.testing.assert_allclose(q[:, :7], np.tile(q0[:7], (len(q), 1)))  # left arm holds still
    t = 0.0
    for seg, p in zip(traj.segments, pts):
        t += seg.duration_s
        reached = dual_arm.fk("right", traj.positions_at(t)[7:]).position_m
        assert np.linalg.norm(reached - p) <= 1e-3


def test_unreachable_or_too_curved_lines_are_refused(dual_arm, ik, planner):
    q0 = _grasp_q14(dual_arm, ik, (-0.2, 0.0, 0.02), (0.2, 0.0, 0.02))
    with pytest.raises(TrajectoryRefused, match="left tool line unreachable"):
        planner.plan_cartesian(q0, {"left": dual_arm.grasp_pose("left", (0.6, 0.0, 0.02))})
    # a deviation limit tighter than what a 2 cm knot spacing can hold must refuse the plan
    strict = TrajectoryPlanner(dual_arm, ik=ik, cartesian=CartesianConfig(max_deviation_m=1e-6))
    with pytest.raises(TrajectoryRefused, match="leaves the straight line"):
        strict.plan_cartesian(q0, {"left": dual_arm.grasp_pose("left", (0.0, 0.2, 0.3))})


def test_cartesian_bad_input(dual_arm, planner):
    with pytest.raises(ConfigError, match="same number"):
        planner.plan_cartesian(dual_arm.q_home_rad, {"left": [Pose((0, 0, 0.2))],
                                                     "right": [Pose((0, 0, 0.2))] * 2})
    with pytest.raises(ConfigError, match="unknown arm"):
        planner.plan_cartesian(dual_arm.q_home_rad, {"middle": Pose((0, 0, 0.2))})
    with pytest.raises(ConfigError, match="IK solver"):
        TrajectoryPlanner(dual_arm).plan_cartesian(dual_arm.q_home_rad, {"left": Pose((0, 0, 0.2))})


def test_positions_at_matches_sample_on_every_segment_kind(dual_arm, ik, planner):
    down = _grasp_q14(dual_arm, ik, (-0.2, 0.1, 0.02), (0.2, -0.1, 0.02))
    lift = planner.plan_cartesian(down, {"right": dual_arm.grasp_pose("right", (0.2, -0.1, 0.2))})
    traj = planner.plan(dual_arm.q_home_rad, down).then(lift).then(JointTrajectory.hold(lift.end_position_rad, 0.3))
    assert len(traj.segments) == 3
    for t in np.linspace(0.0, traj.duration_s, 97):
        np.testing.assert_allclose(traj.positions_at(t), traj.sample(t).position_rad, atol=1e-12)


def test_waypoints_without_stopping_pass_through_faster(dual_arm, ik, planner):
    # a fling-like swing: low in front, high in the middle, far side; direction kept through the via
    # each solve seeded by the previous one, as skills do, so the arms stay on one IK branch
    a = _grasp_q14(dual_arm, ik, (-0.35, 0.15, 0.1), (0.35, -0.15, 0.1), dual_arm.q_retract_rad)
    b = _grasp_q14(dual_arm, ik, (-0.25, 0.15, 0.35), (0.25, -0.15, 0.35), a)
    c = _grasp_q14(dual_arm, ik, (-0.1, 0.15, 0.4), (0.1, -0.15, 0.4), b)
    stop = planner.plan_waypoints([a, b, c])
    flow = planner.plan_waypoints([a, b, c], stop_at_waypoints=False)
    assert flow.duration_s < stop.duration_s
    t_via = flow.segments[0].duration_s
    np.testing.assert_allclose(flow.positions_at(t_via), b, atol=1e-9)
    assert np.max(np.abs(flow.sample(t_via).velocity_rad_s)) > 0.05
    np.testing.assert_allclose(flow.positions_at(flow.duration_s), c, atol=1e-9)
    _assert_within_limits(dual_arm, flow, planner.limits)
    # the shared Ruckig input must not keep the via velocities for later rest-to-rest plans
    after = planner.plan(a, c)
    np.testing.assert_allclose(after.sample(0.0).velocity_rad_s, 0.0, atol=1e-12)
