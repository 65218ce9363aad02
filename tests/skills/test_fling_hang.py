"""The fling's lay-down placed from the front camera's hang (how far the cloth hangs below the
tools once lifted), against the kinematic fake robot whose front camera shows a sheet hanging
0.35 m below its top edge."""
import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from kinematics.errors import ConfigError
from skills.config import FlingConfig
from skills.fling import Fling, swing_profile_m
from skills.params import OBS_FRAME_KEY, OBS_MASK_KEY, LineGraspParams
from skills_testkit import FakeBackend, LinearPlanner, PassClearance, flat_frame, overhead_camera, rect_mask

CAM = overhead_camera()
SHEET_DROP_M = 0.35  # hanging_sheet_frame's default


def _px(x, y):
    return CAM.project(np.array([[x, y, 0.0]]))[0]


def _run_fling(dual_arm, ik, cfg):
    be = FakeBackend(dual_arm, rope_length_m=0.6)
    leaf = Fling("fling", "/params/fling", cfg)
    leaf.setup(backend=be, ik=ik, planner=LinearPlanner(), dual_arm=dual_arm, clearance=PassClearance())
    towel = rect_mask(int(_px(-0.25, 0.2)[0]), int(_px(0.25, 0.2)[0]), int(_px(0, 0.2)[1]), int(_px(0, -0.2)[1]))
    bb = py_trees.blackboard.Blackboard
    bb.set(OBS_FRAME_KEY, flat_frame(0.005, towel))
    bb.set(OBS_MASK_KEY, towel)
    a, b = _px(-0.24, -0.19), _px(0.24, -0.19)
    bb.set("/params/fling", LineGraspParams(tuple((a + b) / 2), 0.0, float(np.linalg.norm(b - a))))
    for _ in range(5000):
        leaf.tick_once()
        if leaf.status != Status.RUNNING:
            return leaf, be
    raise AssertionError("fling still RUNNING")


def _tool_path_m(dual_arm, trajectories):
    pts = []
    for traj in trajectories:
        for t in np.linspace(0.0, traj.duration_s, 200):
            q = traj.positions_at(t)
            pts.append(np.mean([dual_arm.fk(a, q[dual_arm.arm_slice(a)]).position_m for a in ("left", "right")],
                               axis=0))
    return np.array(pts)


def test_the_hang_is_measured_once_lifted_and_places_the_front_point_at_the_cloths_bottom(dual_arm, ik):
    cfg = FlingConfig(front_bottom_m=0.02, lay_bottom_points_m=())
    leaf, be = _run_fling(dual_arm, ik, cfg)
    assert leaf.status == Status.SUCCESS
    log = leaf.stretch_log
    # One front image per stretch measurement, and one more after the lift.
    assert sum(1 for e in be.log if e == ("capture", "front")) == len(log.sags_m) + 1
    # Stretched past taut the fake sheet's top edge is straight: it hangs its drop below the tools.
    assert log.hang_m == pytest.approx(SHEET_DROP_M, abs=0.01)
    y_front, z_front = swing_profile_m(cfg, log.hang_m)[1]
    assert z_front == pytest.approx(log.hang_m + 0.02)
    path = _tool_path_m(dual_arm, be.executed)
    assert np.min(np.linalg.norm(path[:, 1:] - [y_front, z_front], axis=1)) < 0.01
    # Without the hang (default config) the swing reaches the front at the fling height instead.
    assert swing_profile_m(cfg)[1][1] == cfg.fling_height_m


def test_a_fling_without_hang_relative_heights_does_not_read_the_front_camera_after_the_stretch(dual_arm, ik):
    leaf, be = _run_fling(dual_arm, ik, FlingConfig())
    assert sum(1 for e in be.log if e == ("capture", "front")) == len(leaf.stretch_log.sags_m)
    assert np.isnan(leaf.stretch_log.hang_m)


def test_hang_relative_heights_stay_between_the_release_and_the_swing_height():
    cfg = FlingConfig(swing_clearance_m=0.05, front_bottom_m=-1.0, lay_bottom_points_m=((0.1, 5.0),))
    (_, z_swing), (_, z_front), (_, z_lay), (_, z_release) = swing_profile_m(cfg, hang_m=0.40)
    assert z_swing == pytest.approx(0.45)
    assert z_front == z_release == cfg.release_height_m
    assert z_lay == pytest.approx(z_swing)
    with pytest.raises(ConfigError, match="lay_bottom_points_m"):
        FlingConfig(lay_bottom_points_m=((-0.1, 0.0),))
    with pytest.raises(ConfigError, match="lay_velocity_scale"):
        FlingConfig(lay_velocity_scale=0.0)


def _tool_gap_m(dual_arm, trajectories):
    gaps = []
    for traj in trajectories:
        for t in np.linspace(0.0, traj.duration_s, 100):
            q = traj.positions_at(t)
            left, right = (dual_arm.fk(a, q[dual_arm.arm_slice(a)]).position_m for a in ("left", "right"))
            gaps.append(abs(right[0] - left[0]))
    return np.array(gaps)


def test_the_lay_down_widens_the_grip_by_lay_extra_width_and_releases_at_the_stretched_width(dual_arm, ik):
    cfg = FlingConfig(lay_extra_width_m=0.05, max_width_m=0.75)
    leaf, be = _run_fling(dual_arm, ik, cfg)
    assert leaf.status == Status.SUCCESS
    stretched = leaf.stretch_log.widths_m[-1]
    # The trajectory that ends where the grippers open is the swing (lay-down included).
    first_open = be.log.index(("open", "left"))
    swing = be.executed[sum(1 for e in be.log[:first_open] if e[0] == "execute") - 1]
    gaps = _tool_gap_m(dual_arm, [swing])
    assert gaps.max() == pytest.approx(min(stretched + 0.05, 0.75), abs=0.005)
    assert gaps[-1] == pytest.approx(stretched, abs=0.005)


def test_the_lay_down_is_planned_on_its_own_at_the_scaled_joint_speed_limits(dual_arm, ik):
    from kinematics.trajectory import TrajectoryPlanner
    from skills.base import SkillInputs
    from skills.fling import plan_fling, plan_swing
    from skills.motion import MotionPlanner
    planner = TrajectoryPlanner(dual_arm, ik=ik)
    motion = MotionPlanner(dual_arm, ik, planner, PassClearance())
    a, b = _px(-0.2, -0.02), _px(0.2, -0.02)
    towel = rect_mask(int(_px(-0.25, 0.2)[0]), int(_px(0.25, 0.2)[0]), int(_px(0, 0.2)[1]), int(_px(0, -0.2)[1]))
    inputs = SkillInputs(LineGraspParams(tuple((a + b) / 2), 0.0, float(np.linalg.norm(b - a))),
                         flat_frame(0.005, towel), towel, dual_arm.q_retract_rad)
    plan = plan_fling(motion, inputs, FlingConfig(lay_velocity_scale=1.0))
    move_to_line = next(p for p in plan.phases if p.label == "to fling line").trajectory
    q_line = move_to_line.positions_at(move_to_line.duration_s)
    fast = plan_swing(motion, q_line, 0.4, inputs.q_start_rad, FlingConfig(lay_velocity_scale=1.0))
    slow = plan_swing(motion, q_line, 0.4, inputs.q_start_rad, FlingConfig(lay_velocity_scale=0.3))
    assert [p.label for p in fast][:3] == ["lift clear of table", "hang", "swing"]
    assert [p.label for p in slow][:4] == ["lift clear of table", "hang", "swing", "lay down"]
    lay = slow[3].trajectory
    vmax = np.tile(planner.limits.velocity_rad_s, 2)
    peak = max(np.max(np.abs(lay.sample(t).velocity_rad_s) / vmax) for t in np.linspace(0, lay.duration_s, 300))
    assert 0.2 < peak <= 0.3 + 1e-6
    # The forward swing stops at the front; the lay-down from there takes several times longer.
    assert slow[2].trajectory.duration_s + lay.duration_s > 2.0 * fast[2].trajectory.duration_s
