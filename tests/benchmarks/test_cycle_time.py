"""benchmarks.cycle_time: the phase record adds up, and its aggregation (synthetic records; the
benchmark's own runs are not made here)."""
import numpy as np
import pytest
from py_trees.common import Status

from benchmarks import cycle_time as ct
from benchmarks.cycle_time import FREE, HELD, INSTANT, SETTLE, PhaseRecord, RunRecord
from skills.phases import PhaseTime


def _run(primitive, phases, status="SUCCESS", garment="towel", seed=2000, wall_s=None):
    recs = tuple(PhaseRecord(label, kind, s, w, n, phys) for label, kind, s, w, n, phys in phases)
    robot = sum(p.robot_s for p in recs)
    return RunRecord(primitive, garment, seed, status, "" if status == "SUCCESS" else "no cloth grasped: x",
                     robot, sum(p.wall_s for p in recs) if wall_s is None else wall_s, 0.0, 0, recs, 0.9, "0" * 16)


def test_phase_kind_follows_what_the_arms_do():
    assert ct.phase_kind("Move", False, 1.0) == FREE
    assert ct.phase_kind("Move", True, 1.0) == HELD
    assert ct.phase_kind("Hold", True, 0.3) == HELD  # a fling's hang
    assert ct.phase_kind("Hold", False, 1.0) == SETTLE
    assert ct.phase_kind("CloseGrippers", False, 0.0) == INSTANT


def test_phase_records_join_phases_and_metered_periods_by_clock():
    times = (PhaseTime("approach", "Move", 0.0, 0.1, False), PhaseTime("grasp", "CloseGrippers", 0.1, 0.0, False),
             PhaseTime("lift", "Move", 0.1, 0.05, True))
    steps = [(0.0, 0.05, 0.001, False), (0.05, 0.05, 0.002, False), (0.1, 0.05, 0.4, True)]
    approach, grasp, lift = ct.phase_records(times, steps)
    assert (approach.periods, approach.physics_periods, approach.wall_s) == (2, 0, pytest.approx(0.003))
    assert (grasp.kind, grasp.periods) == (INSTANT, 0)
    assert (lift.kind, lift.periods, lift.physics_periods, lift.wall_s) == (HELD, 1, 1, pytest.approx(0.4))


def test_breakdown_means_add_up_and_failures_stay_out_of_the_medians():
    runs = [_run("pick_place", [("approach", FREE, 1.0, 0.1, 30, 0), ("grasp", INSTANT, 0.0, 0.0, 0, 0),
                                ("lift", HELD, 0.5, 2.0, 15, 15), ("settle", SETTLE, 1.0, 3.0, 30, 30)]),
            _run("pick_place", [("approach", FREE, 2.0, 0.2, 60, 6), ("lift", HELD, 1.5, 4.0, 45, 45)], seed=2001),
            _run("pick_place", [("approach", FREE, 9.0, 0.2, 270, 0)], status="FAILURE", seed=2002)]
    b = ct.phase_breakdown(runs)["pick_place"]
    assert (b["runs"], b["ok"]) == (3, 2) and b["failed"] == ["towel seed 2002: no cloth grasped: x"]
    assert b["median_s"] == pytest.approx(3.0) and b["mean_s"] == pytest.approx(3.0)
    assert list(b["phases"]) == ["approach", "grasp", "lift", "settle"]  # plan order
    assert b["phases"]["settle"] == {"kind": SETTLE, "mean_s": 0.5, "median_s": 0.5}  # 0 s where a run has none
    assert sum(p["mean_s"] for p in b["phases"].values()) == pytest.approx(b["mean_s"])

    kinds = ct.kind_totals(runs)
    assert kinds[FREE]["robot_s"] == pytest.approx(12.0) and kinds[FREE]["wall_s"] == pytest.approx(0.5)
    assert kinds[FREE]["at_rest_share"] == pytest.approx(1 - 6 / 360)
    assert kinds[HELD]["wall_per_robot_s"] == pytest.approx(6.0 / 2.0) and kinds[HELD]["at_rest_share"] == 0.0


def test_table_rows_hold_now_and_goal_for_what_was_measured():
    runs = [_run("fling", [("swing", HELD, 10.0, 5.0, 300, 300)], wall_s=8.0),
            _run("fling", [("swing", HELD, 20.0, 5.0, 600, 600)], garment="tshirt", wall_s=40.0),
            _run("fold", [("fold over", HELD, 6.0, 1.0, 180, 180)], wall_s=2.0)]
    rows = ct.table_rows(runs)
    assert rows["fling, robot seconds (median)"] == {"now": 15.0, "goal": 8.0}
    assert rows["one fold step (both arms), robot seconds (median)"]["now"] == 6.0
    assert "pick & place, robot seconds (median)" not in rows  # not measured: no row
    assert rows["dry-run real-time factor, towel (these skills, no perception)"]["now"] == pytest.approx(16.0 / 10.0)
    assert rows["dry-run real-time factor, T-shirt (these skills, no perception)"]["now"] == pytest.approx(0.5)
    record = ct.build_record(runs, {"seed_split": "development", "seeds": [2000], "garments": ["towel", "tshirt"],
                                    "command": "python -m benchmarks.cycle_time", "commit": "abc", "wall_s": 1.0})
    text = ct.render_markdown(record)
    assert "| fling, robot seconds (median) | 15.00 | <= 8 |" in text and "### one fold step" in text


def test_phase_durations_of_a_real_skill_add_up_to_its_duration():
    """Pybullet, one short skill: a pick & place whose grasp closes on bare table fails and goes
    back to the start; every control period it took is some phase's, the way back included."""
    import py_trees

    from benchmarks.skills import make_rig, observe, pixel_of, run_leaf
    from skills.params import PickPlaceParams
    from skills.pick_place import PickPlace
    rig = make_rig("towel")
    try:
        w = rig.world
        observe(w)
        bare = np.array([-0.35, -0.36, 0.0])  # beside the flat towel (0.5 x 0.4 m about the centre)
        py_trees.blackboard.Blackboard.set("/params/pp", PickPlaceParams(pixel_of(w, bare),
                                                                         pixel_of(w, bare + [0.08, 0.0, 0.0])))
        leaf = PickPlace("pick_place", "/params/pp")
        status, res, _ = run_leaf(leaf, rig)
    finally:
        rig.close()
    assert status == Status.FAILURE and res.reason.startswith("no cloth grasped")
    labels = [t.label for t in leaf.phase_times]
    assert labels[:3] == ["approach", "descend", "grasp"] and labels[-1] == "return to start"
    assert res.duration_s > 1.0
    assert sum(t.duration_s for t in leaf.phase_times) == pytest.approx(res.duration_s, abs=1e-9)
    for a, b in zip(leaf.phase_times, leaf.phase_times[1:]):
        assert b.start_s == pytest.approx(a.end_s, abs=1e-9)


def _within(traj, limits, dual_arm, dt=1e-3):
    """Sampled position, velocity, acceleration and (finite-difference) jerk within ``limits``;
    returns the peak |velocity| per joint."""
    v14, a14, j14 = limits.as_arrays14()
    s = [traj.sample(t) for t in np.arange(0.0, traj.duration_s + dt, dt)]
    q, v, a = (np.array([getattr(x, f) for x in s]) for f in ("position_rad", "velocity_rad_s", "acceleration_rad_s2"))
    assert np.all(q >= dual_arm.q_lower_rad - 1e-9) and np.all(q <= dual_arm.q_upper_rad + 1e-9)
    assert np.all(np.abs(v) <= v14 * (1 + 1e-6)) and np.all(np.abs(a) <= a14 * (1 + 1e-6))
    assert np.all(np.abs(np.diff(a, axis=0)) / dt <= j14 * 1.02)
    return np.abs(v).max(axis=0)


def test_park_moves_run_at_the_gen3_urdf_limits_and_within_them():
    """The approach from the park pose and the retreat to it are planned at Kinova's URDF speeds
    (faster than the planner's MoveIt "hard" limits, never past the URDF's); the moves near or with
    the cloth keep the planner's limits."""
    from kinematics.clearance import ClearanceChecker
    from kinematics.dls import DlsIK
    from kinematics.dual_arm import DualArm
    from kinematics.trajectory import JointLimits, TrajectoryPlanner
    from skills.approach import approach_and_grasp, release_and_retreat
    from skills.config import GraspMotionConfig
    from skills.motion import MotionPlanner
    dual_arm = DualArm()
    ik = DlsIK(dual_arm)
    planner = TrajectoryPlanner(dual_arm, ik=ik)
    motion = MotionPlanner(dual_arm, ik, planner, ClearanceChecker(dual_arm))
    cfg = GraspMotionConfig()
    grasps = {arm: dual_arm.grasp_pose(arm, xyz) for arm, xyz in (("left", (-0.2, -0.15, 0.01)),
                                                                  ("right", (0.2, -0.15, 0.01)))}
    q_park = dual_arm.q_retract_rad
    got = approach_and_grasp(motion, q_park, grasps, cfg)
    back = release_and_retreat(motion, got.q_end_rad, ("left", "right"), q_park, cfg)
    moves = {p.label: p.trajectory for p in got.phases + back.phases if hasattr(p, "trajectory")}
    urdf = JointLimits.gen3_urdf()
    assert urdf.velocity_rad_s == (1.3963,) * 4 + (1.2218,) * 3
    assert urdf.acceleration_rad_s2 == planner.limits.acceleration_rad_s2
    for label in ("approach", "retreat"):
        peak = _within(moves[label], urdf, dual_arm)
        assert np.any(peak > np.tile(planner.limits.velocity_rad_s, 2) + 1e-3), label  # faster than before
        slower = motion.trajectory(moves[label].start_position_rad, [moves[label].end_position_rad])
        assert moves[label].duration_s < slower.duration_s
    for label in ("descend", "lift clear"):
        _within(moves[label], planner.limits, dual_arm)
    # park_limits="planner": the approach as it was, at the planner's own limits
    before = GraspMotionConfig(park_limits="planner")
    assert before.park_joint_limits() is None
    old = approach_and_grasp(motion, q_park, grasps, before).phases[0].trajectory
    _within(old, planner.limits, dual_arm)
    assert old.duration_s == pytest.approx(motion.trajectory(q_park, [moves["approach"].end_position_rad]).duration_s)
    assert moves["approach"].duration_s < old.duration_s
