import numpy as np
import pytest

from kinematics.clearance import ClearanceChecker, ClearanceConfig
from kinematics.errors import ConfigError, TrajectoryRefused
from kinematics.trajectory import JointTrajectory, TrajectoryPlanner

BODY_BELOW_TOOL_M = 0.120 - 0.085  # gripper body bottom face sits 35 mm above the pinch point


@pytest.fixture(scope="module")
def checker(dual_arm):
    return ClearanceChecker(dual_arm)


@pytest.fixture()
def planner(dual_arm, ik):
    return TrajectoryPlanner(dual_arm, ik=ik)


def _q14(dual_arm, ik, left_xyz, right_xyz, **kw):
    out = []
    for arm, xyz in (("left", left_xyz), ("right", right_xyz)):
        r = ik.solve(arm, dual_arm.grasp_pose(arm, xyz, **kw), dual_arm.q_retract_rad[dual_arm.arm_slice(arm)])
        assert r.success, r.reason
        out.append(r.q_rad)
    return np.concatenate(out)


def test_pairs_cover_arm_arm_and_table_without_fingers(checker):
    names = checker.pair_names
    assert ("left_left_finger_link", "right_right_finger_link") in names
    table_links = {a for a, b in names if b == "table"}
    assert "left_gripper_base_link" in table_links and "right_forearm_link" in table_links
    assert not any("finger" in a or a.endswith("_base_link") and "gripper" not in a for a in table_links)


def test_min_distance_matches_all_pairs(dual_arm, checker):
    for q in (dual_arm.q_home_rad, dual_arm.q_retract_rad):
        assert checker.min_distance_m(q) == pytest.approx(np.min(checker.distances_m(q)))


def test_top_down_grasp_table_distance_is_the_gripper_body_height(dual_arm, ik, checker):
    # fingers are excluded, so the closest thing to the table is the body's flat bottom face
    for h in (0.0, 0.03, 0.08):
        q = _q14(dual_arm, ik, (-0.2, 0.1, h), (0.2, -0.1, h))
        d = checker.distances_m(q)
        table = [x for (a, b), x in zip(checker.pair_names, d) if b == "table"]
        assert min(table) == pytest.approx(h + BODY_BELOW_TOOL_M, abs=1.5e-3)  # IK tolerance 1 mm


def test_safe_plan_passes(dual_arm, ik, checker, planner):
    traj = planner.plan(dual_arm.q_retract_rad, _q14(dual_arm, ik, (-0.2, 0.1, 0.02), (0.2, -0.1, 0.02)))
    report = checker.require(traj)
    assert report.ok and report.reason == ""
    assert report.arm_arm_distance_m > 0.2
    assert report.arm_table_distance_m == pytest.approx(0.02 + BODY_BELOW_TOOL_M, abs=1.5e-3)
    assert report.samples < 100


def test_colliding_plan_is_refused(dual_arm, ik, checker, planner):
    traj = planner.plan(dual_arm.q_retract_rad, _q14(dual_arm, ik, (0.0, 0.0, 0.1), (0.01, 0.0, 0.1)))
    report = checker.check(traj)
    assert not report.ok and report.min_distance_m < 0
    assert report.pair[0].startswith("left_") and report.pair[1].startswith("right_")
    assert 0 < report.worst_time_s <= traj.duration_s
    with pytest.raises(TrajectoryRefused, match="clearance"):
        checker.require(traj)


def test_gripper_body_into_the_table_is_refused(dual_arm, ik, checker, planner):
    traj = planner.plan(dual_arm.q_retract_rad, _q14(dual_arm, ik, (-0.2, 0.1, -0.05), (0.2, -0.1, 0.1)))
    report = checker.check(traj)
    assert not report.ok
    assert report.pair[1] == "table" and report.pair[0].startswith("left_")


def test_refinement_finds_a_pass_between_coarse_samples(dual_arm, ik):
    # the left gripper sweeps across the right one: both ends are clear, the middle is not
    start = _q14(dual_arm, ik, (0.0, -0.3, 0.12), (0.05, 0.0, 0.12))
    goal = _q14(dual_arm, ik, (0.0, 0.3, 0.12), (0.05, 0.0, 0.12))
    goal[7:] = start[7:]
    traj = TrajectoryPlanner(dual_arm).plan(start, goal)
    one_interval = ClearanceConfig(initial_interval_s=1e3)
    refined = ClearanceChecker(dual_arm, one_interval).check(traj)
    coarse = ClearanceChecker(dual_arm, ClearanceConfig(initial_interval_s=1e3, refine_tolerance_m=1e3)).check(traj)
    assert coarse.ok and coarse.samples == 2
    assert not refined.ok and refined.samples > 2


def test_hold_trajectory_and_bad_input(dual_arm, checker):
    report = checker.check(JointTrajectory.hold(dual_arm.q_retract_rad, 0.0))
    assert report.ok and report.samples == 1
    with pytest.raises(ConfigError, match="shape"):
        checker.min_distance_m(np.zeros(7))
    with pytest.raises(ConfigError, match="finite"):
        checker.check(JointTrajectory.hold(dual_arm.q_retract_rad, 1.0), min_clearance_m=float("nan"))
    with pytest.raises(ConfigError, match="refine_tolerance_m"):
        ClearanceConfig(refine_tolerance_m=0.0)


def test_joint_levers_bound_how_fast_distances_change(dual_arm, checker):
    # the refinement is only sound if sum_j lever_j |dq_j| bounds every pair's distance change
    rng = np.random.default_rng(2)
    lo, hi = np.maximum(dual_arm.q_lower_rad, -np.pi), np.minimum(dual_arm.q_upper_rad, np.pi)
    left, right = dual_arm.arm_slice("left"), dual_arm.arm_slice("right")
    names = checker.pair_names
    for _ in range(100):
        q = rng.uniform(lo, hi)
        dq = rng.normal(0.0, 0.02, 14)
        change = np.abs(checker.distances_m(q + dq) - checker.distances_m(q))
        moved = checker.levers_m * np.abs(dq)
        for (a, b), c in zip(names, change):
            if b == "table":
                bound = moved[left if a.startswith("left_") else right].sum()
            else:
                bound = moved.sum()
            assert c <= bound + 1e-9, (a, b, c, bound)
