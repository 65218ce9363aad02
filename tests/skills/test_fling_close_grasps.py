"""Fling planning from grasps too close together for two upright grippers (a crumpled T-shirt's
shoulders lie 5-21 cm apart): real IK, Ruckig trajectories and clearance checks, synthetic frame."""
import numpy as np
import pytest

from kinematics.clearance import ClearanceChecker
from kinematics.trajectory import TrajectoryPlanner
from skills.base import SkillInputs
from skills.config import FlingConfig
from skills.errors import ClearanceRefused
from skills.fling import plan_fling
from skills.motion import MotionPlanner
from skills.params import LineGraspParams
from skills_testkit import flat_frame, overhead_camera, rect_mask

CAM = overhead_camera()
PILE = rect_mask(260, 380, 180, 300)  # a 0.2 m pile around the table centre


def _px(x, y, z=0.03):
    return CAM.project(np.array([[x, y, z]]))[0]


def _inputs(dual_arm, gap_m):
    a, b = _px(-gap_m / 2, -0.02), _px(gap_m / 2, -0.02)
    params = LineGraspParams(tuple((a + b) / 2), 0.0, float(np.linalg.norm(b - a)))
    return SkillInputs(params, flat_frame(0.03, PILE), PILE, dual_arm.q_retract_rad)


@pytest.fixture(scope="module")
def motion(dual_arm, ik):
    return MotionPlanner(dual_arm, ik, TrajectoryPlanner(dual_arm, ik=ik), ClearanceChecker(dual_arm))


def _grasp_tool_axis(motion, plan):
    """World direction of each tool's z axis (the approach axis) at the grasp."""
    descend = next(p for p in plan.phases if p.label == "descend").trajectory
    q = descend.positions_at(descend.duration_s)
    da = motion.dual_arm
    return {arm: da.fk(arm, q[da.arm_slice(arm)]).rotation[:, 2] for arm in ("left", "right")}


def test_grasps_8_cm_apart_are_refused_upright_and_planned_with_the_wrists_tilted_apart(motion, dual_arm):
    inputs = _inputs(dual_arm, 0.08)
    with pytest.raises(ClearanceRefused):
        plan_fling(motion, inputs, FlingConfig(close_grasp_tilts_rad=()))
    plan = plan_fling(motion, inputs, FlingConfig())
    axis = _grasp_tool_axis(motion, plan)
    # Each tool axis points down and toward the other arm: the fingertips meet, the wrists lean out.
    assert axis["left"][2] < -0.5 and axis["right"][2] < -0.5
    assert axis["left"][0] > 0.2 and axis["right"][0] < -0.2
    assert np.linalg.norm(plan.grasp_m["left"][:2] - plan.grasp_m["right"][:2]) == pytest.approx(0.08, abs=0.01)


def test_grasps_far_apart_keep_the_requested_upright_wrists(motion, dual_arm):
    plan = plan_fling(motion, _inputs(dual_arm, 0.40), FlingConfig())
    axis = _grasp_tool_axis(motion, plan)
    assert axis["left"][2] < -0.999 and axis["right"][2] < -0.999
