import numpy as np
import pytest

from skills.errors import NoClothGrasped
from skills.phases import CheckHolding, CloseGrippers, Hold, Move, OpenGrippers, PhaseRunner, Replan
from skills_testkit import FakeBackend, LinearTrajectory


def test_runner_steps_once_per_tick_and_chains_instant_phases(dual_arm):
    be = FakeBackend(dual_arm)
    q0 = be.q.copy()
    q1 = q0 + 0.1
    runner = PhaseRunner(be, [Move(LinearTrajectory([q0, q1]), "a"), CloseGrippers(("left",)),
                              OpenGrippers(("left",)), Hold(0.1, label="h")])
    runner.start()
    ticks = 0
    while runner.tick():
        ticks += 1
    assert np.allclose(be.q, q1)
    assert [e[0] for e in be.log] == ["execute", "close", "open", "hold"]
    # 0.1 rad at 1 rad/s = 3 periods of 1/30 s, then a 0.1 s hold = 3 more
    assert 5 <= ticks <= 7


def test_move_replans_from_the_measured_joints_when_the_start_is_off(dual_arm):
    be = FakeBackend(dual_arm)
    planned_start = be.q + 0.01
    calls = []

    def replan(q):
        calls.append(q)
        return LinearTrajectory([q, q + 0.05])
    runner = PhaseRunner(be, [Move(LinearTrajectory([planned_start, planned_start + 0.05]), "m", replan=replan)])
    runner.start()
    assert len(calls) == 1 and np.allclose(calls[0], be.q)


def test_missed_grasp_and_lost_cloth_raise_no_cloth_grasped(dual_arm):
    be = FakeBackend(dual_arm, catch={"left": False, "right": True})
    with pytest.raises(NoClothGrasped, match="left arm closed on no cloth"):
        PhaseRunner(be, [CloseGrippers(("right", "left"))]).start()
    be.holding = {"left": False, "right": True}
    with pytest.raises(NoClothGrasped, match="left arm lost the cloth"):
        PhaseRunner(be, [CheckHolding(("right", "left"))]).start()


def test_replan_inserts_phases_planned_at_run_time(dual_arm):
    be = FakeBackend(dual_arm)
    seen = []

    def build(backend):
        seen.append(backend.joint_positions_rad())
        return [OpenGrippers(("right",), label="late")]
    runner = PhaseRunner(be, [Replan(build), Hold(0.05)])
    runner.start()
    assert [p.label for p in runner.started] == ["replan", "late", "hold"]
    assert len(seen) == 1
