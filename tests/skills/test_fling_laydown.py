"""The fling's lay-down: planned on its own after the forward swing, at scaled joint speed limits."""
import numpy as np
import pytest

from kinematics.errors import ConfigError
from skills.config import FlingConfig
from skills.params import LineGraspParams
from skills_testkit import PassClearance, flat_frame, overhead_camera, rect_mask

CAM = overhead_camera()


def _px(x, y):
    return CAM.project(np.array([[x, y, 0.0]]))[0]


def test_lay_velocity_scale_is_checked():
    with pytest.raises(ConfigError, match="lay_velocity_scale"):
        FlingConfig(lay_velocity_scale=0.0)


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
