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
from trees.keys import ACTION_LOG_KEY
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
