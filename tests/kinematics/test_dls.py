import numpy as np
import pytest

from kinematics.dls import DlsConfig, DlsIK
from kinematics.errors import ConfigError
from kinematics.pose import Pose, rot_y

N_POSES = 500


def _check_result(dual_arm, arm, target, result):
    lo, hi = dual_arm.lower_rad(arm), dual_arm.upper_rad(arm)
    assert np.all(result.q_rad >= lo) and np.all(result.q_rad <= hi)
    # errors are re-measured by FK, not taken from the solver's own report
    reached = dual_arm.fk(arm, result.q_rad)
    pos_err = np.linalg.norm(reached.position_m - target.position_m)
    cos = (np.trace(reached.rotation.T @ target.rotation) - 1) / 2
    rot_err = np.arccos(np.clip(cos, -1, 1))
    assert pos_err <= 1e-3 + 1e-9
    assert rot_err <= 0.01 + 1e-9
    assert result.position_error_m == pytest.approx(pos_err, abs=1e-9)


@pytest.mark.parametrize("warm", [False, True], ids=["cold", "warm"])
def test_round_trip_on_random_reachable_poses(dual_arm, ik, workspace_samples, warm):
    samples = workspace_samples(N_POSES, seed=11 if warm else 7)
    rng = np.random.default_rng(3)
    successes = 0
    for arm, q_true, target in samples:
        q_init = q_true + rng.normal(0.0, 0.05, 7) if warm else None
        result = ik.solve(arm, target, q_init)
        if result.success:
            successes += 1
            _check_result(dual_arm, arm, target, result)
        else:
            assert result.reason
    assert successes / len(samples) >= 0.99


def test_warm_start_stays_near_the_start(dual_arm, ik, workspace_samples):
    for arm, q_true, target in workspace_samples(50, seed=5):
        result = ik.solve(arm, target, q_true + 0.02)
        assert result.success
        assert np.max(np.abs(result.q_rad - q_true)) < 0.2


def test_top_down_grasps_over_the_cloth_are_solved(dual_arm, ik):
    # bases at x = -+0.6 m: these points lie 0.3-0.67 m from the base, inside the 0.2-0.72 m ring
    for arm, x in (("left", -0.3), ("left", 0.0), ("right", 0.3), ("right", 0.0)):
        for y in (-0.3, 0.0, 0.3):
            target = dual_arm.grasp_pose(arm, (x, y, 0.01))
            result = ik.solve(arm, target, dual_arm.q_home_rad[dual_arm.arm_slice(arm)])
            assert result.success, (arm, x, y, result.reason)
            _check_result(dual_arm, arm, target, result)


def test_far_target_fails_fast_with_reason(dual_arm, ik):
    result = ik.solve("left", Pose((1.5, 0.0, 0.3)))
    assert not result.success
    assert "out of reach" in result.reason
    assert result.iterations == 0


def test_unreachable_orientation_at_the_edge_of_reach_fails(dual_arm, ik):
    # 0.95 m out from the left shoulder, tool pointing back at the shoulder: the wrist would have to
    # fold back, which leaves the rest of the chain far too short
    shoulder = np.array([-0.6, 0.0, 0.2848])
    target = Pose(shoulder + [0.95, 0.0, 0.0], rot_y(-np.pi / 2))
    result = ik.solve("left", target)
    assert not result.success
    assert "no convergence" in result.reason
    assert result.position_error_m > 1e-3 or result.orientation_error_rad > 0.01
    assert np.all(result.q_rad >= dual_arm.lower_rad("left"))
    assert np.all(result.q_rad <= dual_arm.upper_rad("left"))


def test_solve_is_deterministic(dual_arm, workspace_samples):
    ik = DlsIK(dual_arm, DlsConfig(seed=4))
    arm, _, target = workspace_samples(1, seed=9)[0]
    a = ik.solve(arm, target, np.zeros(7))
    ik.solve("right", dual_arm.fk("right", np.ones(7)))
    b = ik.solve(arm, target, np.zeros(7))
    np.testing.assert_array_equal(a.q_rad, b.q_rad)


def test_bad_input_raises_config_error(dual_arm, ik):
    target = dual_arm.fk("left", dual_arm.q_home_rad[:7])
    with pytest.raises(ConfigError, match="unknown arm"):
        ik.solve("up", target)
    with pytest.raises(ConfigError, match="Pose"):
        ik.solve("left", (0.1, 0.2, 0.3))
    with pytest.raises(ConfigError, match="finite"):
        ik.solve("left", target, np.full(7, np.nan))
    with pytest.raises(ConfigError, match="shape"):
        ik.solve("left", target, np.zeros(3))
    with pytest.raises(ConfigError, match="finite"):
        Pose((np.nan, 0, 0))
    with pytest.raises(ConfigError, match="reflection"):
        Pose((0, 0, 0), np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ConfigError, match="damping"):
        DlsConfig(damping=-1.0)
