"""The motion monitor (skills.monitor) on the kinematic fake robot: joints follow the commanded
trajectory exactly, so every number the monitor measures is known here."""
from dataclasses import dataclass

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from kinematics.errors import ConfigError
from kinematics.trajectory import JointLimits, TrajectoryPlanner
from skills.backend import RobotBackend
from skills.errors import BackendFailure, FailureCategory
from skills.monitor import MonitorConfig, MonitoredBackend, MonitorViolation
from skills.params import OBS_FRAME_KEY, OBS_MASK_KEY, SKILL_RESULT_KEY, PickPlaceParams
from skills.pick_place import PickPlace
from skills_testkit import FakeBackend, LinearPlanner, PassClearance, flat_frame, overhead_camera, rect_mask

LIMITS = JointLimits.gen3_urdf()
TOL = MonitorConfig().tolerance
J2 = 1  # left arm joint_2 (index in the 14-vector)


@dataclass
class CosineMove:
    """q0 -> q1 with a half-cosine profile: peak velocity |dq| pi / (2T), peak acceleration
    |dq| pi^2 / (2T^2)."""

    q0: np.ndarray
    q1: np.ndarray
    duration_s: float

    def positions_at(self, t_s):
        s = (1 - np.cos(np.pi * min(max(t_s, 0.0), self.duration_s) / self.duration_s)) / 2
        return self.q0 + (self.q1 - self.q0) * s


@dataclass
class Jump:
    """Stands still, then jumps ``dq`` in one control period at ``at_s`` (a too-fast step)."""

    q0: np.ndarray
    dq: np.ndarray
    at_s: float = 0.31  # between the 9th and the 10th control step
    duration_s: float = 0.6

    def positions_at(self, t_s):
        return self.q0 + (self.dq if t_s >= self.at_s else 0.0)


def run_to_end(backend, max_steps=2000):
    for _ in range(max_steps):
        if not backend.step():
            return
    raise AssertionError("still busy")


def monitored(dual_arm, mode="record", q0=None, **kw):
    fake = FakeBackend(dual_arm, q0=q0)
    return fake, MonitoredBackend(fake, dual_arm, config=MonitorConfig(mode=mode, **kw))


def a_jump(q0, rad=0.3, joint=J2):
    dq = np.zeros(14)
    dq[joint] = rad
    return Jump(np.asarray(q0, dtype=float), dq)


def test_a_planned_trajectory_at_the_limits_and_a_hold_give_no_violations(dual_arm):
    fake, mon = monitored(dual_arm)
    q0 = fake.q.copy()
    q1 = q0 + np.array([0.8, -0.6, 0.5, 0.7, -0.9, 0.6, 1.0, -0.8, 0.6, -0.5, 0.7, 0.9, -0.6, -1.0])
    traj = TrajectoryPlanner(dual_arm, limits=LIMITS).plan(q0, q1)
    mon.execute(traj)
    run_to_end(mon)
    mon.hold(0.5)
    run_to_end(mon)
    assert mon.violations == [] and mon.n_violations == 0
    n = int(np.ceil(traj.duration_s * 30 - 1e-6)) + int(np.ceil(0.5 * 30 - 1e-6))
    assert abs(mon.steps_checked - n) <= 1
    s = mon.summary()
    # the planner runs at the limits, so the finite differences come close to them: they are measured
    assert 0.9 < s["peak_velocity"]["ratio"] <= 1.0 + 1e-6
    assert 0.8 < s["peak_acceleration"]["ratio"] <= 1.0 + 1e-6


def test_a_too_fast_step_is_a_velocity_violation_in_record_mode(dual_arm):
    fake, mon = monitored(dual_arm, mode="record")
    mon.execute(a_jump(fake.q, 0.3))
    run_to_end(mon)
    vel = [v for v in mon.violations if v.kind == "velocity"]
    assert len(vel) == 1, mon.violations
    v = vel[0]
    assert (v.arm, v.joint) == ("left", 2)
    assert v.value == pytest.approx(0.3 * 30)
    assert v.limit == pytest.approx(LIMITS.velocity_rad_s[1])
    assert v.threshold == pytest.approx(TOL * LIMITS.velocity_rad_s[1])
    assert v.time_s == pytest.approx(10 / 30)
    assert mon.violation_counts["velocity"] == 1
    assert ("stop", None) not in fake.log  # record mode only records


def test_a_too_fast_step_in_enforce_mode_stops_opens_both_grippers_and_raises_with_the_numbers(dual_arm):
    fake, mon = monitored(dual_arm, mode="enforce")
    fake.holding = {"left": True, "right": True}
    mon.execute(a_jump(fake.q, 0.3, joint=7 + 3))  # right arm joint_4
    with pytest.raises(BackendFailure) as e:
        run_to_end(mon)
    msg = str(e.value)
    assert msg.startswith("backend: motion monitor stopped both arms and opened the grippers: velocity: "
                          "right arm joint_4 at 9.000 rad/s (limit 1.396 rad/s"), msg
    assert e.value.category == FailureCategory.BACKEND
    assert ("stop", None) in fake.log and ("open", "left") in fake.log and ("open", "right") in fake.log
    assert not fake.busy and fake.holding == {"left": False, "right": False}
    # the jump is also an acceleration; velocity is named first
    assert {(v.kind, v.arm, v.joint) for v in mon.violations} == {("velocity", "right", 4),
                                                                  ("acceleration", "right", 4)}


def test_too_much_acceleration_at_a_safe_speed_is_an_acceleration_violation(dual_arm):
    fake, mon = monitored(dual_arm)
    # peak velocity 0.9 x the limit, peak acceleration (TOL + 1) x the limit
    v, a = 0.9 * LIMITS.velocity_rad_s[1], (TOL + 1) * LIMITS.acceleration_rad_s2[1]
    t = np.pi * v / a
    dq = np.zeros(14)
    dq[J2] = 2 * v * t / np.pi
    mon.execute(CosineMove(fake.q.copy(), fake.q + dq, t))
    run_to_end(mon)
    kinds = {(x.kind, x.arm, x.joint) for x in mon.violations}
    assert kinds == {("acceleration", "left", 2)}, mon.violations


def test_a_position_beyond_a_joint_limit_is_caught(dual_arm):
    fake, mon = monitored(dual_arm)
    q0 = fake.q.copy()
    upper = dual_arm.q_upper_rad[J2]  # joint_2: +-2.24 rad in the URDF
    q1 = q0.copy()
    q1[J2] = upper + 0.1
    mon.execute(CosineMove(q0, q1, 6.0))  # slow: nothing but the position is wrong
    run_to_end(mon)
    pos = [v for v in mon.violations if v.kind == "position"]
    assert pos and {(v.arm, v.joint) for v in mon.violations} == {("left", 2)}
    assert all(v.kind == "position" for v in mon.violations)
    assert pos[0].limit == pytest.approx(2.24)
    assert pos[0].threshold == pytest.approx(2.24 + mon.monitor_config.position_tolerance_rad)
    assert pos[-1].value == pytest.approx(upper + 0.1)
    # enforce mode on the same motion raises
    fake2, mon2 = monitored(dual_arm, mode="enforce")
    mon2.execute(CosineMove(q0, q1, 6.0))
    with pytest.raises(BackendFailure, match=r"position: left arm joint_2 at 2\.2[5-9]\d rad \(limit 2\.240 rad"):
        run_to_end(mon2)


def test_non_finite_joints_are_a_position_violation(dual_arm):
    fake, mon = monitored(dual_arm)
    fake.q[5] = np.nan
    mon.step()
    assert [(v.kind, v.arm, v.joint) for v in mon.violations] == [("position", "left", 6)]


def test_teleports_between_motions_and_time_stepped_outside_the_monitor_are_no_violations(dual_arm):
    fake, mon = monitored(dual_arm)
    q0 = fake.q.copy()
    slow = 0.3
    for k in range(2):
        start = fake.q.copy()
        mon.execute(CosineMove(start, start + slow, 1.5))
        run_to_end(mon)
        mon.step()  # an idle step, then a teleport of 0.5 rad (15 rad/s if it were one period's motion)
        fake.q = q0 + 0.8
        mon.step()
        fake.q = q0 + 0.4 * k  # and one straight before the next execute
    # a motion, a teleport, and straight on to the next execute (no idle step in between)
    start = fake.q.copy()
    mon.execute(CosineMove(start, start - slow, 1.0))
    run_to_end(mon)
    fake.q = q0 + 0.6
    # the inner backend stepped on its own mid-motion: the next monitored step must not count the
    # distance covered meanwhile as one control period's
    start = fake.q.copy()
    mon.execute(CosineMove(start, start + slow, 1.0))
    for _ in range(3):
        mon.step()
    for _ in range(10):
        fake.step()
    run_to_end(mon)
    assert mon.violations == [], mon.violations
    assert 0 < mon.summary()["peak_velocity"]["ratio"] < 0.5  # 0.3 rad pi / 2 s over the J5-J7 limit: 0.39


def test_judging_resumes_after_a_gap(dual_arm):
    fake, mon = monitored(dual_arm)
    jump = a_jump(fake.q, 0.3)
    jump.at_s, jump.duration_s = 0.51, 1.0  # between the 15th and the 16th step
    mon.execute(jump)
    for _ in range(2):
        mon.step()
    for _ in range(5):
        fake.step()
    run_to_end(mon)
    assert [(v.kind, v.time_s) for v in mon.violations if v.kind == "velocity"] == [
        ("velocity", pytest.approx(16 / 30))]


def test_other_attributes_forward_to_the_wrapped_backend(dual_arm):
    fake, mon = monitored(dual_arm)
    assert isinstance(mon, RobotBackend)
    assert mon.log is fake.log and mon.executed is fake.executed
    assert mon.rope_length_m == fake.rope_length_m and mon.wrapped is fake
    fake.config = object()  # a PybulletWorld's config and dual_arm are read through the wrapper too
    assert mon.config is fake.config and mon.dual_arm is fake.dual_arm
    assert mon.control_period_s == fake.control_period_s
    mon.close_gripper("left")
    assert mon.is_holding("left") and fake.holding["left"]
    assert mon.capture("overhead").depth_m.shape == (480, 640)
    with pytest.raises(AttributeError):
        mon.no_such_attribute  # noqa: B018


def test_clearance_below_the_bar_is_a_violation_naming_the_pair(dual_arm):
    from kinematics.clearance import ClearanceChecker
    checker = ClearanceChecker(dual_arm)
    fake = FakeBackend(dual_arm)  # home: both tools over the table centre, ~4 cm apart
    home_d = checker.min_distance_m(fake.q)
    ok = MonitoredBackend(fake, dual_arm, clearance=checker, config=MonitorConfig(mode="record"))
    ok.hold(0.1)
    run_to_end(ok)
    assert ok.violations == [] and ok.summary()["min_clearance_m"] == pytest.approx(home_d)
    mon = MonitoredBackend(fake, dual_arm, clearance=checker,
                           config=MonitorConfig(mode="enforce", min_clearance_m=home_d + 0.01))
    mon.hold(0.1)
    with pytest.raises(BackendFailure, match=r"clearance: left_\w+ and right_\w+ \d+\.\d mm apart"):
        mon.step()
    (v,) = mon.violations
    assert v.kind == "clearance" and v.arm == "both" and v.value == pytest.approx(home_d)


def test_off_mode_only_forwards(dual_arm):
    fake, mon = monitored(dual_arm, mode="off")
    mon.execute(a_jump(fake.q, 0.3))
    run_to_end(mon)
    assert mon.violations == [] and mon.steps_checked == 0 and len(fake.executed) == 1


def test_config_is_checked():
    for bad in (dict(mode="warn"), dict(tolerance=0.9), dict(position_tolerance_rad=-1.0),
                dict(min_clearance_m=float("nan"))):
        with pytest.raises(ConfigError):
            MonitorConfig(**bad)
    v = MonitorViolation(1.0, "velocity", "left", 2, 2.0, 1.3963, 1.5)
    with pytest.raises(Exception):
        v.value = 0.0  # frozen


def test_a_skill_leaf_turns_a_monitor_stop_into_a_backend_failure(dual_arm, ik):
    cam = overhead_camera()

    def px(x, y):
        return tuple(cam.project(np.array([[x, y, 0.0]]))[0])

    towel = rect_mask(*[int(v) for v in (px(-0.25, 0.2)[0], px(0.25, 0.2)[0], px(-0.25, 0.2)[1],
                                          px(-0.25, -0.2)[1])])
    fake = FakeBackend(dual_arm)
    # the fake planner's straight joint segments run at 1 rad/s: far over these limits
    mon = MonitoredBackend(fake, dual_arm, limits=JointLimits.kortex_conservative().scaled(0.3))
    leaf = PickPlace("pp", "/params/pp")
    leaf.setup(backend=mon, ik=ik, planner=LinearPlanner(), dual_arm=dual_arm, clearance=PassClearance())
    bb = py_trees.blackboard.Blackboard
    bb.set(OBS_FRAME_KEY, flat_frame(0.005, towel))
    bb.set(OBS_MASK_KEY, towel)
    bb.set("/params/pp", PickPlaceParams(px(-0.2, 0.1), px(-0.1, -0.1)))
    for _ in range(2000):
        leaf.tick_once()
        if leaf.status != Status.RUNNING:
            break
    res = bb.get(SKILL_RESULT_KEY)
    assert leaf.status == Status.FAILURE
    assert res.category == FailureCategory.BACKEND
    assert "motion monitor stopped both arms" in res.reason and "velocity" in res.reason, res.reason
    assert ("stop", None) in fake.log and ("open", "left") in fake.log and ("open", "right") in fake.log
    assert mon.violations and mon.violations[0].kind == "velocity"
