"""A one-arm fold (one pick, one place: a T-shirt sleeve) against the kinematic fake robot."""
import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from skills.fold import Fold
from skills.params import OBS_FRAME_KEY, OBS_MASK_KEY, SKILL_RESULT_KEY, FoldParams
from skills_testkit import FakeBackend, LinearPlanner, PassClearance, flat_frame, overhead_camera, rect_mask

CAM = overhead_camera()


def px(x, y, z=0.0):
    return tuple(CAM.project(np.array([[x, y, z]]))[0])


CLOTH = rect_mask(*[int(v) for v in (px(-0.3, 0.2)[0], px(0.4, 0.2)[0], px(-0.3, 0.2)[1], px(-0.3, -0.2)[1])])


def _run(params, dual_arm, ik):
    be = FakeBackend(dual_arm)
    leaf = Fold("fold", "/params/fold")
    leaf.setup(backend=be, ik=ik, planner=LinearPlanner(), dual_arm=dual_arm, clearance=PassClearance())
    py_trees.blackboard.Blackboard.set(OBS_FRAME_KEY, flat_frame(0.005, CLOTH))
    py_trees.blackboard.Blackboard.set(OBS_MASK_KEY, CLOTH)
    py_trees.blackboard.Blackboard.set("/params/fold", params)
    for _ in range(5000):
        leaf.tick_once()
        if leaf.status != Status.RUNNING:
            break
    return leaf, be


def _moved(be, sl):
    return any(not np.allclose(t.positions_at(0.0)[sl], t.positions_at(t.duration_s)[sl]) for t in be.executed)


def test_one_pair_folds_with_the_arm_that_reaches_and_leaves_the_other_still(dual_arm, ik):
    # A cuff out on the right (+x) carried 25 cm inward onto the body: the right arm's job.
    leaf, be = _run(FoldParams((px(0.33, 0.0),), (px(0.08, 0.0),)), dual_arm, ik)
    assert leaf.status == Status.SUCCESS, py_trees.blackboard.Blackboard.get(SKILL_RESULT_KEY)
    assert set(leaf.last_plan.pick_m) == {"right"}
    assert not _moved(be, dual_arm.arm_slice("left"))
    # The fold over ends at the place, released short of it by place_short_m toward the pick.
    fold_over = be.executed[3]  # approach, descend, lift, fold over, lift clear, retreat
    end = dual_arm.fk("right", fold_over.positions_at(fold_over.duration_s)[dual_arm.arm_slice("right")]).position_m
    assert end[:2] == pytest.approx([0.08 + leaf.config.place_short_m, 0.0], abs=0.01)


def test_a_forced_arm_is_used(dual_arm, ik):
    leaf, be = _run(FoldParams((px(0.05, 0.1),), (px(-0.1, 0.1),), arm="left"), dual_arm, ik)
    assert leaf.status == Status.SUCCESS
    assert set(leaf.last_plan.pick_m) == {"left"}
    assert not _moved(be, dual_arm.arm_slice("right"))


def test_three_pairs_or_unmatched_places_are_refused(dual_arm, ik):
    for params in (FoldParams((px(0, 0),) * 3, (px(0, 0.1),) * 3), FoldParams((px(0, 0),), (px(0, 0.1),) * 2)):
        leaf, _ = _run(params, dual_arm, ik)
        assert leaf.status == Status.FAILURE
        assert "two picks and two places (or one of each)" in py_trees.blackboard.Blackboard.get(SKILL_RESULT_KEY).reason
    leaf, _ = _run(FoldParams((px(0, 0),), (px(0, 0.1),), arm="middle"), dual_arm, ik)
    assert leaf.status == Status.FAILURE and "arm must be one of" in py_trees.blackboard.Blackboard.get(SKILL_RESULT_KEY).reason
