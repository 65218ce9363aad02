"""Issue #4's fling claim in the pybullet dry-run on three towel seeds (the 10-seed figures, T-shirt
included, come from ``python -m benchmarks.skills --only fling``). Grasp pixels are the adjacent
corners' nodes projected into the overhead image (simulator ground truth)."""
import pytest

from benchmarks.skills import FLING_CLEAN_SPREAD_M, fling_trial

pytestmark = pytest.mark.slow


def test_fling_of_a_crumpled_towel_by_adjacent_corners_lays_it_out_and_tracks_the_plan():
    # On seeds 0 and 7 each gripper anchors only its corner's own patch; they were development seeds
    # for the lay-down defaults: 0.28 -> 0.79 and 0.19 -> 0.88 (the previous fast back-and-down pull:
    # 0.65 and 0.68). The towel has no self-collision and simulates bit-reproducibly, so the bounds
    # leave only a margin for other machines.
    for seed in (0, 7):
        t = fling_trial("towel", seed)
        assert t.status == "SUCCESS", t
        assert t.coverage_before <= 0.3, t
        assert t.grasp_spread_m <= FLING_CLEAN_SPREAD_M, t
        assert t.coverage_after >= 0.75, t
        assert t.max_tracking_error_m <= 0.01, t


def test_fling_of_a_towel_grasped_with_a_second_layer_still_spreads_it():
    # Seed 1: the crumpled pile puts another layer inside one gripper's 2 cm pinch region (held
    # nodes 53 cm apart on the flat mesh), so the towel hangs folded and cannot fling open
    # (0.15 -> 0.32; 0.31 before the lay-down defaults).
    t = fling_trial("towel", 1)
    assert t.status == "SUCCESS", t
    assert t.coverage_after >= t.coverage_before + 0.1, t
    assert t.max_tracking_error_m <= 0.01, t
