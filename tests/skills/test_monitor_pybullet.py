"""The motion monitor around the real pybullet world: a pick & place on a flat towel, every control
step checked in enforce mode, ends with no violation. The peaks it prints (run with -s) are what
``MonitorConfig.tolerance`` rests on."""
import json

import pytest

from benchmarks.skills import Rig, make_rig, pick_place_trial
from kinematics.clearance import ClearanceChecker
from skills.monitor import MonitorConfig, MonitoredBackend

pytestmark = pytest.mark.slow


def test_a_pick_and_place_through_the_monitor_in_enforce_mode_has_no_violations():
    rig = make_rig("towel")
    world = rig.world
    da = world.dual_arm
    monitor = MonitoredBackend(world, da, clearance=ClearanceChecker(da), config=MonitorConfig(mode="enforce"))
    trial = pick_place_trial(0, Rig(monitor, {**rig.deps, "backend": monitor}))  # closes the world
    summary = monitor.summary()
    print("\nmonitor:", json.dumps(summary))
    assert trial.status == "SUCCESS", (trial, summary)
    assert trial.error_m <= 0.03, trial
    assert monitor.violations == [] and monitor.n_violations == 0, summary
    assert monitor.steps_checked > 100, summary
    tol = monitor.monitor_config.tolerance
    assert 0.5 < summary["peak_velocity"]["ratio"] < tol, summary
    assert 0.0 < summary["peak_acceleration"]["ratio"] < tol, summary
    assert summary["min_clearance_m"] > monitor.monitor_config.min_clearance_m, summary
