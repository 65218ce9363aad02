"""A skill whose last motion leaves the arms short of its end fails as STOPPED_SHORT with the
numbers (skills.base.SkillLeaf._check_arrival), on the kinematic fake robot."""
import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from kinematics.errors import ConfigError
from skills.config import ArrivalConfig
from skills.errors import FailureCategory
from skills.params import OBS_FRAME_KEY, OBS_MASK_KEY, SKILL_RESULT_KEY, PickPlaceParams
from skills.pick_place import PickPlace
from skills_testkit import FakeBackend, LinearPlanner, PassClearance, flat_frame, overhead_camera, rect_mask

CAM = overhead_camera()


def px(x, y):
    return tuple(CAM.project(np.array([[x, y, 0.0]]))[0])


class CutsOneMotion(FakeBackend):
    """Ends the ``cut``-th executed trajectory (from 1) ``short_s`` before its end, the way a
    protective stop or a dropped controller goal does: the arm stays where it is, nothing is busy."""

    def __init__(self, dual_arm, cut: int | None = None, short_s: float = 0.3):
        super().__init__(dual_arm)
        self.cut, self.short_s = cut, short_s
        self.was_cut = False

    def step(self):
        busy = super().step()
        traj = self._traj
        if (busy and traj is not None and len(self.executed) == self.cut and not self.was_cut
                and self.t - self._t0 >= traj.duration_s - self.short_s):
            self._traj = None
            self.was_cut = True
            return False
        return busy


def pick_place(dual_arm, ik, backend, arrival=None):
    leaf = PickPlace("pp", "/params/pp")
    leaf.setup(backend=backend, ik=ik, planner=LinearPlanner(), dual_arm=dual_arm, clearance=PassClearance(),
               arrival=arrival)
    mask = rect_mask(200, 440, 140, 340)
    py_trees.blackboard.Blackboard.set(OBS_FRAME_KEY, flat_frame(0.005, mask))
    py_trees.blackboard.Blackboard.set(OBS_MASK_KEY, mask)
    py_trees.blackboard.Blackboard.set("/params/pp", PickPlaceParams(px(-0.2, 0.1), px(-0.1, -0.1)))
    for _ in range(5000):
        leaf.tick_once()
        if leaf.status != Status.RUNNING:
            return leaf.status, py_trees.blackboard.Blackboard.get(SKILL_RESULT_KEY)
    raise AssertionError("leaf still RUNNING")


def motions(dual_arm, ik) -> int:
    be = FakeBackend(dual_arm)
    assert pick_place(dual_arm, ik, be)[0] == Status.SUCCESS
    return len(be.executed)


def test_a_skill_whose_last_motion_stops_short_fails_with_the_category(dual_arm, ik):
    n = motions(dual_arm, ik)
    be = CutsOneMotion(dual_arm, cut=n)
    status, result = pick_place(dual_arm, ik, be)
    assert be.was_cut
    assert status == Status.FAILURE and not result.success
    assert result.category == FailureCategory.STOPPED_SHORT
    # the numbers: the retreat runs at 1 rad/s on the fake, cut 0.3 s before its end
    assert result.reason.startswith("stopped short: the arms ended 'retreat' short of its end: left ")
    assert "tolerance 0.020 rad" in result.reason
    err = float(result.reason.split("left ")[1].split(" rad")[0])
    assert 0.25 <= err <= 0.35
    # then as after any failure: grippers open, the arms taken back to where the skill began
    assert not any(be.holding.values())
    assert len(be.executed) == n + 1 and np.allclose(be.q, dual_arm.q_home_rad, atol=1e-6)


def test_within_the_tolerance_the_skill_succeeds(dual_arm, ik):
    n = motions(dual_arm, ik)
    be = CutsOneMotion(dual_arm, cut=n)
    status, result = pick_place(dual_arm, ik, be, ArrivalConfig(tolerance_rad=0.5))
    assert be.was_cut and status == Status.SUCCESS and result.success


def test_an_earlier_motion_cut_short_is_not_this_failure(dual_arm, ik):
    # The next motion re-plans from where the arm stopped (skills.approach.move), so the skill
    # still ends where it should.
    be = CutsOneMotion(dual_arm, cut=2, short_s=0.05)
    status, result = pick_place(dual_arm, ik, be)
    assert be.was_cut and status == Status.SUCCESS and result.success


def test_the_setting_is_checked(dual_arm, ik):
    with pytest.raises(ConfigError):
        ArrivalConfig(tolerance_rad=0.0)
    with pytest.raises(ConfigError):
        PickPlace("pp", "/params/pp").setup(backend=FakeBackend(dual_arm), ik=ik, planner=LinearPlanner(),
                                            dual_arm=dual_arm, clearance=PassClearance(), arrival=0.02)
