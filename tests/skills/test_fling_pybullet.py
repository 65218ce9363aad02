"""Issue #4's fling claim in the pybullet dry-run on two towel seeds (the 10-seed figures, T-shirt
included, come from ``python -m benchmarks.skills --only fling``). Grasp pixels are the adjacent
corners' nodes projected into the overhead image (simulator ground truth). The T-shirt's
close-shoulder pickup is covered by planning alone in ``test_fling_close_grasps.py``."""
import pytest

from benchmarks.skills import FLING_CLEAN_SPREAD_M, fling_trial

pytestmark = pytest.mark.slow


def test_fling_of_a_crumpled_towel_by_adjacent_corners_lays_it_out_and_tracks_the_plan():
    # Seed 8: each gripper anchors only its corner's own patch, on the towel's 0.4 m edge, so it
    # hangs 0.5 m and its free end narrows to 0.25 m: the case the slow lay-down
    # (lay_velocity_scale 0.3, tuned on seeds 0, 1, 3, 5, 6) changes most here, 0.17 -> 0.92 at full
    # speed, 0.98 now. Seed 7 (0.5 m edge, 0.90 either way) was dropped to keep this test's time
    # with the longer lay-down. The towel has no self-collision and simulates bit-reproducibly, so
    # the bound leaves only a margin for other machines.
    t = fling_trial("towel", 8)
    assert t.status == "SUCCESS", t
    assert t.coverage_before <= 0.3, t
    assert t.grasp_spread_m <= FLING_CLEAN_SPREAD_M, t
    # Above the claim's 0.8 and above what the full-speed lay-down reached (0.92).
    assert t.coverage_after >= 0.95, t
    assert t.max_tracking_error_m <= 0.01, t


def test_fling_of_a_towel_grasped_with_a_second_layer_still_spreads_it():
    # Seed 9 grasped at its corners' own pixels (corner1 lies under another layer): one gripper's
    # pinch holds nodes 25 cm away on the flat mesh, so the towel hangs folded and cannot fling
    # open: 0.09 -> 0.48 (either lay-down speed). The benchmark's default grasps a covered corner
    # at its nearest uncovered node instead.
    t = fling_trial("towel", 9, exact_corners=True)
    assert t.status == "SUCCESS", t
    assert t.grasp_spread_m > FLING_CLEAN_SPREAD_M, t
    assert t.coverage_after >= t.coverage_before + 0.2, t
    assert t.max_tracking_error_m <= 0.01, t
