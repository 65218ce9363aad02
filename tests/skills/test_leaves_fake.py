"""Leaf logic against a kinematic fake robot (no physics): non-blocking ticks, failure reasons,
interruption. The physics claims are in test_skills_pybullet.py."""
import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from kinematics.errors import ConfigError
from skills.config import FlingConfig
from skills.fling import Fling
from skills.fold import Fold
from skills.params import (OBS_FRAME_KEY, OBS_MASK_KEY, SKILL_RESULT_KEY, FoldParams, LineGraspParams,
                           PickPlaceParams)
from skills.pick_drag import PickDrag
from skills.pick_place import PickPlace
from skills_testkit import FakeBackend, LinearPlanner, PassClearance, flat_frame, overhead_camera, rect_mask

CAM = overhead_camera()


def px(x, y, z=0.0):
    return tuple(CAM.project(np.array([[x, y, z]]))[0])


TOWEL = rect_mask(*[int(v) for v in (px(-0.25, 0.2)[0], px(0.25, 0.2)[0], px(-0.25, 0.2)[1], px(-0.25, -0.2)[1])])


def put(key, value):
    py_trees.blackboard.Blackboard.set(key, value)


def make(leaf, dual_arm, ik, backend=None, clearance=None):
    backend = backend or FakeBackend(dual_arm)
    leaf.setup(backend=backend, ik=ik, planner=LinearPlanner(), dual_arm=dual_arm,
               clearance=clearance or PassClearance())
    put(OBS_FRAME_KEY, flat_frame(0.005, TOWEL))
    put(OBS_MASK_KEY, TOWEL)
    return leaf, backend


def run(leaf, max_ticks=5000):
    for _ in range(max_ticks):
        leaf.tick_once()
        if leaf.status != Status.RUNNING:
            return leaf.status
    raise AssertionError("leaf still RUNNING")


def result():
    return py_trees.blackboard.Blackboard.get(SKILL_RESULT_KEY)


def corners_params():
    a, b = np.array(px(-0.24, -0.19)), np.array(px(0.24, -0.19))
    c = (a + b) / 2
    return LineGraspParams(tuple(c), 0.0, float(np.linalg.norm(b - a)))


def test_fling_runs_to_success_one_period_per_tick_and_stretches_until_taut(dual_arm, ik):
    leaf, be = make(Fling("fling", "/params/fling"), dual_arm, ik, backend=FakeBackend(dual_arm, rope_length_m=0.6))
    put("/params/fling", corners_params())
    leaf.tick_once()
    assert leaf.status == Status.RUNNING
    assert be.t == pytest.approx(be.control_period_s)
    assert run(leaf) == Status.SUCCESS
    assert result().success and result().caught_cloth and result().skill == "fling"
    log = leaf.stretch_log
    assert log.stop_reason.startswith(("taut", "sag settled")), log
    # grasped 0.48 m apart, the fake sheet is taut at 0.6 m: the stretch must stop near it, at most
    # one step past (at 0.598 m the rope still sags 2.1 cm, above the 1.5 cm taut threshold)
    assert log.widths_m[0] == pytest.approx(0.48, abs=0.005) and len(log.widths_m) >= 3
    taut_width = log.widths_m[len(log.sags_m) - 1]  # the last measured; then the pull past taut
    assert 0.55 <= taut_width <= 0.60 + FlingConfig().stretch_step_m + 1e-9
    assert log.widths_m[-1] == pytest.approx(taut_width + FlingConfig().past_taut_m)
    assert ("open", "left") in be.log and ("open", "right") in be.log
    assert not any(be.holding.values())
    assert np.allclose(be.q, dual_arm.q_home_rad, atol=1e-6)  # retreated to where it began


def test_fling_front_camera_is_read_during_stretch(dual_arm, ik):
    leaf, be = make(Fling("fling", "/params/fling"), dual_arm, ik, backend=FakeBackend(dual_arm, rope_length_m=0.6))
    put("/params/fling", corners_params())
    run(leaf)
    assert sum(1 for e in be.log if e == ("capture", "front")) == len(leaf.stretch_log.sags_m) >= 2


def test_fling_pulls_past_taut_once_without_measuring_again(dual_arm, ik):
    cfg = FlingConfig(past_taut_m=0.04)
    leaf, be = make(Fling("fling", "/params/fling", cfg), dual_arm, ik, backend=FakeBackend(dual_arm, rope_length_m=0.6))
    put("/params/fling", corners_params())
    assert run(leaf) == Status.SUCCESS
    log = leaf.stretch_log
    assert log.stop_reason.startswith(("taut", "sag settled")), log
    # the last width is the extra pull, made after the last front-camera measurement
    assert len(log.widths_m) == len(log.sags_m) + 1
    assert log.widths_m[-1] == pytest.approx(log.widths_m[-2] + 0.04)
    assert sum(1 for e in be.log if e == ("capture", "front")) == len(log.sags_m)


def test_unreachable_pixel_fails_with_reason_and_commands_no_motion(dual_arm, ik):
    leaf, be = make(Fling("fling", "/params/fling"), dual_arm, ik)
    # right image edge at the middle row lies 2 cm from the right base: inside its reach hole
    put("/params/fling", LineGraspParams((500.0, 240.0), 0.0, 270.0))
    assert run(leaf) == Status.FAILURE
    assert result().reason.startswith("unreachable"), result().reason
    assert be.executed == [] and not any(e[0] == "close" for e in be.log)


def test_missed_grasp_fails_with_reason_and_opens_grippers(dual_arm, ik):
    be = FakeBackend(dual_arm, catch={"left": True, "right": False})
    leaf, be = make(Fling("fling", "/params/fling"), dual_arm, ik, backend=be)
    put("/params/fling", corners_params())
    assert run(leaf) == Status.FAILURE
    assert result().reason.startswith("no cloth grasped: right arm"), result().reason
    assert ("stop", None) in be.log and not any(be.holding.values())
    # ...and the arms went back to where the skill began instead of hovering over the cloth
    assert np.allclose(be.q, dual_arm.q_home_rad, atol=1e-6)
    tools = [dual_arm.fk(a, be.q[dual_arm.arm_slice(a)]).position_m for a in ("left", "right")]
    assert all(t[2] > 0.2 for t in tools)


def test_terminate_while_returning_after_a_failure_stops_and_keeps_the_reason(dual_arm, ik):
    be = FakeBackend(dual_arm, catch={"left": False, "right": True})
    leaf, be = make(Fling("fling", "/params/fling"), dual_arm, ik, backend=be)
    put("/params/fling", corners_params())
    for _ in range(5000):
        leaf.tick_once()
        if leaf._recovery is not None:
            break
    leaf.tick_once()
    assert leaf.status == Status.RUNNING and be.busy
    leaf.stop(Status.INVALID)
    assert not be.busy and not any(be.holding.values())
    assert result().reason.startswith("no cloth grasped: left arm") and "interrupted" in result().reason


def test_clearance_refusal_is_reported(dual_arm, ik):
    leaf, be = make(PickPlace("pp", "/params/pp"), dual_arm, ik, clearance=PassClearance(refuse=True))
    put("/params/pp", PickPlaceParams(px(-0.2, 0.1), px(-0.1, -0.1)))
    assert run(leaf) == Status.FAILURE
    assert result().reason.startswith("clearance"), result().reason
    assert be.executed == []


def test_missing_or_wrong_parameters_fail_as_invalid_input(dual_arm, ik):
    leaf, _ = make(PickPlace("pp", "/params/pp"), dual_arm, ik)
    assert run(leaf) == Status.FAILURE
    assert result().reason.startswith("invalid input: no parameters at blackboard key /params/pp")
    put("/params/pp", corners_params())
    assert run(leaf) == Status.FAILURE
    assert "needs PickPlaceParams" in result().reason


def test_terminate_mid_motion_stops_arms_and_opens_both_grippers(dual_arm, ik):
    leaf, be = make(Fling("fling", "/params/fling"), dual_arm, ik)
    put("/params/fling", corners_params())
    for _ in range(400):  # well into the lift: cloth held
        leaf.tick_once()
        if any(be.holding.values()):
            break
    for _ in range(5):
        leaf.tick_once()
    assert leaf.status == Status.RUNNING and be.busy
    leaf.stop(Status.INVALID)
    assert not be.busy and not any(be.holding.values())
    assert ("open", "left") in be.log and ("open", "right") in be.log
    q = be.q.copy()
    be.step()
    assert np.array_equal(be.q, q)  # nothing left running
    assert result().success is False and result().reason.startswith("interrupted")


def test_setup_without_dependencies_is_a_config_error(dual_arm):
    with pytest.raises(ConfigError, match="backend"):
        Fling("fling", "/p").setup(ik=object(), planner=object(), dual_arm=dual_arm, clearance=object())
    with pytest.raises(ConfigError):
        Fling("fling", "relative/key")


def test_pick_place_uses_the_nearer_arm_and_lowers_onto_the_place_point(dual_arm, ik):
    leaf, be = make(PickPlace("pp", "/params/pp"), dual_arm, ik)
    put("/params/pp", PickPlaceParams(px(0.2, 0.1), px(0.15, -0.1)))
    assert run(leaf) == Status.SUCCESS
    plan = leaf.last_plan
    assert plan.arm == "right"
    q_lower_end = be.executed[4].positions_at(1e9)  # approach, descend, lift, carry, lower
    tool = dual_arm.fk("right", q_lower_end[7:]).position_m
    assert np.allclose(tool, plan.place_m, atol=2e-3)
    assert np.allclose(plan.place_m[:2], [0.15, -0.1], atol=2e-3)
    # the other arm never moved
    assert all(np.allclose(t.positions_at(s)[:7], dual_arm.q_home_rad[:7]) for t in be.executed for s in (0, t.duration_s))


def test_pick_drag_holds_the_centre_point_still_and_drags_the_other_outward(dual_arm, ik):
    leaf, be = make(PickDrag("pd", "/params/pd"), dual_arm, ik)
    a, b = np.array(px(-0.05, 0.0)), np.array(px(0.2, 0.05))
    put("/params/pd", LineGraspParams(tuple((a + b) / 2), float(np.arctan2(*(b - a)[::-1])), float(np.linalg.norm(b - a))))
    assert run(leaf) == Status.SUCCESS
    plan = leaf.last_plan
    assert plan.holder == "left" and plan.dragger == "right"
    drag = be.executed[2]
    start, end = drag.positions_at(0.0), drag.positions_at(drag.duration_s)
    assert np.allclose(start[:7], end[:7])  # holder still
    moved = dual_arm.fk("right", end[7:]).position_m - dual_arm.fk("right", start[7:]).position_m
    outward = plan.grasp_m["right"][:2] - np.zeros(2)
    assert np.dot(moved[:2], outward) / np.linalg.norm(outward) == pytest.approx(plan.drag_distance_m, abs=0.01)


def test_fold_moves_both_arms_to_their_places(dual_arm, ik):
    leaf, be = make(Fold("fold", "/params/fold"), dual_arm, ik)
    put("/params/fold", FoldParams((px(0.24, -0.19), px(-0.24, -0.19)), (px(0.24, 0.19), px(-0.24, 0.19))))
    assert run(leaf) == Status.SUCCESS
    plan = leaf.last_plan
    # released place_short_m (1.5 cm) short of the place pixel, back toward the pick
    assert plan.pick_m["left"][0] < 0 and np.allclose(plan.place_m["left"][:2], [-0.24, 0.175], atol=2e-3)
    fold_move = be.executed[3]
    end = fold_move.positions_at(fold_move.duration_s)
    for arm in ("left", "right"):
        assert np.allclose(dual_arm.fk(arm, end[dual_arm.arm_slice(arm)]).position_m, plan.place_m[arm], atol=2e-3)


def test_a_backend_failure_mid_motion_is_reported_as_such_and_motion_stopped(dual_arm, ik):
    from kinematics.errors import FabricFoldError

    class Exploded(FabricFoldError):
        pass

    class BrokenBackend(FakeBackend):
        def step(self):
            if len(self.executed) >= 2:
                raise Exploded("cloth exploded")
            return super().step()
    leaf, be = make(PickPlace("pp", "/params/pp"), dual_arm, ik, backend=BrokenBackend(dual_arm))
    put("/params/pp", PickPlaceParams(px(-0.2, 0.1), px(-0.1, -0.1)))
    assert run(leaf) == Status.FAILURE
    assert result().reason == "backend: Exploded: cloth exploded"
    assert ("stop", None) in be.log and ("open", "left") in be.log


def test_a_backend_failure_on_the_way_back_is_reported_as_a_backend_failure(dual_arm, ik):
    from kinematics.errors import FabricFoldError

    class Exploded(FabricFoldError):
        pass

    class BreaksOnTheWayBack(FakeBackend):
        def step(self):
            if any(e == ("stop", None) for e in self.log):  # the missed grasp stopped the arms
                raise Exploded("cloth exploded")
            return super().step()
    be = BreaksOnTheWayBack(dual_arm, catch={"left": True, "right": False})
    leaf, be = make(Fling("fling", "/params/fling"), dual_arm, ik, backend=be)
    put("/params/fling", corners_params())
    assert run(leaf) == Status.FAILURE
    reason = result().reason
    assert reason.startswith("backend: Exploded: cloth exploded") and "no cloth grasped: right arm" in reason
