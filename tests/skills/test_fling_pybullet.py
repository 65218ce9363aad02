"""Issue #4's fling claim in the pybullet dry-run on three towel seeds (the 10-seed figures, T-shirt
included, come from ``python -m benchmarks.skills --only fling``). Grasp pixels are the adjacent
corners' nodes projected into the overhead image (simulator ground truth). The T-shirt's
close-shoulder pickup is covered by planning alone in ``test_fling_close_grasps.py``."""
import pytest

from benchmarks.skills import FLING_CLEAN_SPREAD_M, fling_trial

pytestmark = pytest.mark.slow


def test_fling_of_a_crumpled_towel_by_adjacent_corners_lays_it_out_and_tracks_the_plan():
    # Seeds 7 and 8: each gripper anchors only its corner's own patch (7 by the towel's 0.5 m
    # edge, 8 by its 0.4 m edge). Seed 8 was a development seed for the third session's defaults
    # (past_taut_m, lay_points_m), seed 7 was not; neither was for the fourth's slow lay-down
    # (lay_velocity_scale 0.3). Measured 0.19 -> 0.90 and 0.17 -> 0.98 (0.90 / 0.92 with the
    # lay-down at full speed). The towel has no self-collision and simulates bit-reproducibly, so
    # the bound leaves only a margin for other machines.
    for seed in (7, 8):
        t = fling_trial("towel", seed)
        assert t.status == "SUCCESS", t
        assert t.coverage_before <= 0.3, t
        assert t.grasp_spread_m <= FLING_CLEAN_SPREAD_M, t
        assert t.coverage_after >= 0.8, t
        assert t.max_tracking_error_m <= 0.01, t


def test_fling_of_a_towel_grasped_with_a_second_layer_still_spreads_it():
    # Seed 9: one gripper's pinch also holds nodes 25 cm away on the flat mesh (another layer of
    # the pile), so the towel hangs folded and cannot fling open: 0.09 -> 0.48 (either lay-down speed).
    t = fling_trial("towel", 9)
    assert t.status == "SUCCESS", t
    assert t.grasp_spread_m > FLING_CLEAN_SPREAD_M, t
    assert t.coverage_after >= t.coverage_before + 0.2, t
    assert t.max_tracking_error_m <= 0.01, t
