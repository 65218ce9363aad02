"""Each injected fault ends the episode cleanly: no traceback, the documented exit code, grippers
open, arms still, summary.json written, and the record names the fault. The episodes run the
production SkillLeaf (phase runner, failure guard, way back) on a kinematic fake robot
(fake_services.MovingBackend) wrapped by executive.faults.FaultyBackend."""
import json
import signal

import numpy as np
import pytest

from fake_services import (FakeBackend, FakeWorld, MovingBackend, fake_services, frame_checking_masker,
                           moving_services)
from executive.faults import (Fault, FaultSchedule, FaultType, FaultyBackend, InjectedBackendError)
from executive.loop import watchdog_defaults
from executive.run import main
from skills.backend import ARMS, RobotBackend
from skills.errors import FailureCategory
from trees.keys import ACTION_LOG_KEY, OBS_VIEW_CUT_KEY
from trees.observe import OBS_FRAME_FAULTS_KEY


@pytest.fixture
def deadline():
    """A watchdog for the test itself: an episode that hangs fails the test instead of the run."""
    def expire(signum, frame):
        raise AssertionError("the episode did not end within 30 s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, 30.0)
    yield
    signal.setitimer(signal.ITIMER_REAL, 0.0)
    signal.signal(signal.SIGALRM, previous)


def episode(tmp_path, fault, capsys, tree="unfold"):
    faults = fault if isinstance(fault, tuple) else (fault,)
    world = FakeWorld(coverage=0.3)
    inner = MovingBackend(world)
    backend = FaultyBackend(inner, FaultSchedule(faults))
    out = tmp_path / "run"
    with watchdog_defaults(stall_wall_s=0.2):
        rc = main(["--tree", tree, "--out", str(out)],
                  services=moving_services(world, backend, masker=frame_checking_masker()))
    err = capsys.readouterr().err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert [i.fault for i in backend.log] == list(faults)  # they fired
    assert not any(inner.holding.values()) and not inner.busy  # grippers open, arms still
    assert rc == (0 if summary["status"] == "SUCCESS" else 1)
    return rc, summary, backend


def traced(tmp_path, key, every=False):
    """A blackboard key's last value in the episode's trace.jsonl (``every``: each value it took)."""
    values = [json.loads(line).get("blackboard", {}) for line in
              (tmp_path / "run" / "trace.jsonl").read_text().splitlines()]
    values = [v[key] for v in values if key in v]
    return values if every else values[-1]


def test_the_wrapper_is_a_robot_backend():
    assert isinstance(FaultyBackend(FakeBackend(FakeWorld()), FaultSchedule()), RobotBackend)


def test_a_schedule_is_seeded():
    a = FaultSchedule.draw(7, count=5)
    assert a == FaultSchedule.draw(7, count=5) and a.seed == 7 and len(a.faults) == 5
    assert a != FaultSchedule.draw(8, count=5)
    assert {f.kind for f in FaultSchedule.draw(1, kinds=["hung"], count=3).faults} == {FaultType.HUNG}


@pytest.mark.parametrize("at", [5, 25])  # in the lift, in the swing
def test_slip_fails_the_skill_and_the_tree_goes_on(tmp_path, capsys, deadline, at):
    # Response: the skill's grasp checks (skills.phases.CheckHolding) fail it, the leaf goes back
    # to where it began, and the tree observes again and tries the next action.
    rc, summary, _ = episode(tmp_path, Fault(FaultType.SLIP, at, arms=("left",)), capsys)
    first = summary["action_log"][0]
    assert not first["success"] and "lost the cloth" in first["reason"]
    assert rc == 0 and summary["actions"] > 1


def test_stopping_short_refuses_the_next_motion(tmp_path, capsys, deadline):
    # Response: the next trajectory no longer starts where the arm is; the backend refuses it
    # (as the simulator does), the skill fails and the tree goes on.
    rc, summary, _ = episode(tmp_path, Fault(FaultType.STOP_SHORT, 5), capsys)
    first = summary["action_log"][0]
    assert not first["success"] and "away from the current joints" in first["reason"]
    assert rc == 0 and summary["actions"] > 1


def test_stopping_short_in_the_last_motion_fails_the_skill_and_the_tree_goes_on(tmp_path, capsys, deadline):
    # Response: at the skill's end the arms are compared with where its last trajectory ends
    # (skills.base.SkillLeaf._check_arrival); step 45 is in the retreat, 0.1 rad before its end.
    rc, summary, _ = episode(tmp_path, Fault(FaultType.STOP_SHORT, 45), capsys)
    first = summary["action_log"][0]
    assert not first["success"] and "'retreat' short of its end" in first["reason"]
    assert traced(tmp_path, ACTION_LOG_KEY)[0]["category"] == FailureCategory.STOPPED_SHORT.value
    assert rc == 0 and summary["actions"] > 1


def frame_faults(tmp_path) -> list[str]:
    """The frame fault kinds the trace recorded (trees.observe's /observation/frame_faults)."""
    kinds = []
    for faults in traced(tmp_path, OBS_FRAME_FAULTS_KEY, every=True):
        kinds += [f["kind"] for f in faults or () if f["kind"] not in kinds]
    return kinds


@pytest.mark.parametrize("frame,kind", [("nan_depth", "INVALID_DEPTH"), ("zero_depth", "INVALID_DEPTH"),
                                        ("empty_mask", "MASK_REJECTED")])
def test_a_bad_frame_is_captured_again_and_the_episode_goes_on(tmp_path, capsys, deadline, frame, kind):
    # Response: Observe rejects the frame (its own depth check, or the masker's refusal) and
    # captures again after a short wait; the next frame is good.
    rc, summary, _ = episode(tmp_path, Fault(FaultType.BAD_FRAME, 2, frame=frame), capsys)
    assert rc == 0 and summary["status"] == "SUCCESS" and summary["actions"] >= 1
    assert frame_faults(tmp_path) == [kind]


def test_a_stale_frame_is_captured_again_and_the_episode_goes_on(tmp_path, capsys, deadline):
    rc, summary, _ = episode(tmp_path, Fault(FaultType.BAD_FRAME, 3, frame="stale"), capsys)
    assert rc == 0 and summary["status"] == "SUCCESS"
    assert frame_faults(tmp_path) == ["STALE_TIMESTAMP"]


def test_stale_frames_in_a_row_fail_the_episode_naming_the_fault(tmp_path, capsys, deadline):
    stale = tuple(Fault(FaultType.BAD_FRAME, n, frame="stale") for n in (2, 3, 4))
    rc, summary, _ = episode(tmp_path, stale, capsys)
    assert rc == 1 and summary["status"] == "FAILURE"
    reason = summary["failure_reason"]
    assert reason.startswith("observe (after action): stale frame: overhead image unchanged since t=")
    assert "3 captures in a row unusable" in reason


def test_a_backend_exception_in_a_skill_stops_the_episode(tmp_path, capsys, deadline):
    # Response: the leaf's guard turns it into a backend failure; the budget guard stops at once.
    rc, summary, _ = episode(tmp_path, Fault(FaultType.BACKEND_EXCEPTION, 5), capsys)
    assert rc == 1 and summary["status"] == "FAILURE" and summary["actions"] == 1
    assert "the backend failed" in summary["failure_reason"]
    assert "InjectedBackendError" in summary["failure_reason"]


def test_a_backend_exception_outside_a_skill_guard_ends_the_loop(tmp_path, capsys, deadline):
    # The scripted fake leaves do not guard the backend: the tick loop is the last line.
    class Raising(FakeBackend):
        steps = 0

        def step(self):
            Raising.steps += 1
            if Raising.steps == 4:
                raise InjectedBackendError("injected fault: driver error")
            return super().step()

    world = FakeWorld(coverage=0.3, ticks_per_skill=10)
    backend = Raising(world)
    out = tmp_path / "run"
    rc = main(["--tree", "unfold", "--out", str(out)], services=fake_services(world, backend))
    assert rc == 1 and "Traceback" not in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ERROR"
    assert "InjectedBackendError: injected fault: driver error" in summary["failure_reason"]
    assert backend.stopped >= 1 and set(ARMS) <= set(backend.opened)


def test_a_hung_backend_trips_the_watchdog(tmp_path, capsys, deadline):
    # Response: executive.loop's watchdog (the backend clock stands still while the tree ticks).
    rc, summary, backend = episode(tmp_path, Fault(FaultType.HUNG, 5), capsys)
    assert rc == 1 and summary["status"] == "HUNG"
    assert summary["failure_reason"].startswith("hung: no progress")
    assert backend.inner.stopped >= 1


def test_the_watchdog_ignores_ticks_that_take_no_backend_time_for_a_while(tmp_path, capsys, deadline):
    # A fault-free episode with a hair-trigger wall bound still ends normally: the tick bound holds.
    world = FakeWorld(coverage=0.3)
    out = tmp_path / "run"
    with watchdog_defaults(stall_wall_s=1e-6):
        rc = main(["--tree", "unfold", "--out", str(out)], services=moving_services(world))
    assert rc == 0 and json.loads((out / "summary.json").read_text())["status"] == "SUCCESS"


def test_faults_pass_through_when_none_is_due():
    world = FakeWorld()
    inner = MovingBackend(world)
    b = FaultyBackend(inner, FaultSchedule((Fault(FaultType.BAD_FRAME, 3, frame="stale"),)))
    first = b.capture()
    second = b.capture()
    assert second is not first and b.log == []
    assert b.capture() is second and len(b.log) == 1  # capture 3 repeats capture 2
    assert np.array_equal(b.joint_positions_rad(), inner.q)


# ---- off_view: the cloth partly out of the overhead camera's view (issue 23's (e)) ----------------
def test_off_view_slides_the_cloth_before_its_capture():
    world = FakeWorld()
    inner = MovingBackend(world)
    b = FaultyBackend(inner, FaultSchedule((Fault(FaultType.OFF_VIEW, 2, shift_m=(0.0, 0.3)),)))
    first = frame_checking_masker().mask(b.capture())
    assert b.log == [] and not first[0].any()
    second = frame_checking_masker().mask(b.capture())
    assert [i.fault.kind for i in b.log] == [FaultType.OFF_VIEW]
    assert "cloth moved (+0.00, +0.30) m" in b.log[0].detail
    # world +y is image up: 0.3 m at the fake camera's 50 px/m is 15 rows, 5 of them past the top
    rows = np.nonzero(second.any(axis=1))[0]
    assert rows[0] == 0 and rows[-1] == np.nonzero(first.any(axis=1))[0][-1] - 15
    assert b.capture() is not None and len(b.log) == 1  # once


def test_off_view_waits_for_the_grippers_to_be_empty():
    world = FakeWorld()
    inner = MovingBackend(world)
    b = FaultyBackend(inner, FaultSchedule((Fault(FaultType.OFF_VIEW, 1),)))
    inner.close_gripper("left")
    b.capture()
    assert b.log == [] and world.cloth_offset_px == [0.0, 0.0]
    inner.open_gripper("left")
    b.capture()
    assert len(b.log) == 1 and world.cloth_offset_px[1] == pytest.approx(-15.0)


def test_off_view_on_a_backend_that_cannot_move_the_cloth_is_not_injectable():
    class Fixed(MovingBackend):
        displace_cloth = None  # a real cell: nothing moves the cloth on command

    fault = Fault(FaultType.OFF_VIEW, 1)
    b = FaultyBackend(Fixed(FakeWorld()), FaultSchedule((fault,)))
    assert [f for f, _ in b.not_injectable] == [fault]
    assert "cannot move the cloth" in b.not_injectable[0][1]
    b.capture()
    assert b.log == []  # reported, not counted as injected


def view_cuts(tmp_path) -> list:
    return [c for c in traced(tmp_path, OBS_VIEW_CUT_KEY, every=True) if c]


@pytest.mark.parametrize("dy", [0.3, -0.5])  # out past the top; farther, past the bottom
def test_off_view_is_carried_back_into_view_and_the_episode_goes_on(tmp_path, capsys, deadline, dy):
    # Response: Observe finds the mask cut by the image border, the gate stays shut, and the
    # recentre's pick & place carries the cloth toward the view centre until it lies in view.
    rc, summary, backend = episode(tmp_path, Fault(FaultType.OFF_VIEW, 3, shift_m=(0.0, dy)), capsys)
    assert rc == 0 and summary["status"] == "SUCCESS"
    cuts = view_cuts(tmp_path)
    assert cuts and cuts[0]["sides"] == ["top" if dy > 0 else "bottom"]
    carries = [r for r in summary["action_log"] if r["phase"] == "recentre"]
    assert carries and all(r["success"] and r["executed"] for r in carries)
    after = summary["action_log"].index(carries[-1])
    assert any(r["phase"] == "unfold" for r in summary["action_log"][after + 1:])  # it went on
    assert all(abs(x) < 8 for x in backend.inner.world.cloth_offset_px)  # back in view
    assert traced(tmp_path, OBS_VIEW_CUT_KEY) is None


def test_off_view_with_nothing_graspable_in_view_ends_cleanly_naming_the_fault(tmp_path, capsys, deadline):
    # 0.72 m leaves two rows of the box in view: nothing a gripper could close on.
    rc, summary, _ = episode(tmp_path, Fault(FaultType.OFF_VIEW, 3, shift_m=(0.0, 0.72)), capsys)
    assert rc == 1 and summary["status"] == "FAILURE"
    assert summary["failure_reason"].startswith("cloth out of view: cut by the top image border")
    assert "no graspable cloth in view" in summary["failure_reason"]
    assert not any(r["phase"] == "recentre" for r in summary["action_log"])


@pytest.mark.slow
def test_off_view_in_the_dry_run_world_is_seen_as_a_cut_mask():
    # The pybullet world slides its towel; the production masker and view check see it cut.
    from perception.grasping.recentre import view_cut
    from perception.mask import FabricMasker
    from sim.world import PybulletWorld

    with PybulletWorld() as world:
        world.settle(1.0)
        before = world.cloth_nodes_m()
        b = FaultyBackend(world, FaultSchedule((Fault(FaultType.OFF_VIEW, 2, shift_m=(0.0, 0.4)),)))
        masker = FabricMasker()
        assert view_cut(masker.mask(b.capture()), 8) is None
        cut = view_cut(masker.mask(b.capture()), 8)
        assert len(b.log) == 1 and np.allclose(world.cloth_nodes_m() - before, [0.0, 0.4, 0.0], atol=1e-3)
        assert cut is not None and cut.sides == ("top",)
        world.settle(1.0)  # on the table still: nothing fell
