"""The fold's carried-edge path (skills.fold.fold_arc_m): pure geometry, no robot."""
import numpy as np
import pytest

from kinematics.errors import ConfigError
from skills.config import FoldConfig
from skills.fold import fold_arc_m


def _fold(half_m):
    """Pick and place 2 * half_m apart along -y (pick at grasp height, place at the place height)."""
    return np.array([0.10, half_m, 0.01]), np.array([0.10, -half_m, FoldConfig().place_height_m])


def test_a_short_fold_comes_down_onto_the_place_from_above():
    # The towel's second fold (9 cm halves): the circle's last via point is 1.4 cm above the place
    # and its last leg runs 3 cm along the cloth already laid down, dragging the layers under it.
    pick, place = _fold(0.086)
    last = fold_arc_m(pick, place, FoldConfig())[-1]
    run = float(np.linalg.norm(last[:2] - place[:2]))
    drop = float(last[2] - place[2])
    assert run < 0.15 * 0.086
    assert drop > run


def test_a_long_fold_keeps_the_circle():
    # The first fold (18 cm halves) passes high enough; its measured accuracy is the circle's.
    cfg = FoldConfig()
    pick, place = _fold(0.18)
    centre = 0.5 * (pick + place)
    for p in fold_arc_m(pick, place, cfg):
        assert np.hypot(p[1] - centre[1], p[2]) == pytest.approx(cfg.arc_radius_fraction * 0.18, abs=1e-9)


def test_arc_rises_by_the_height_fraction_and_stays_within_the_half_length():
    for half in (0.086, 0.18):
        pick, place = _fold(half)
        pts = fold_arc_m(pick, place, FoldConfig(arc_radius_fraction=0.75, arc_angles_deg=(30.0, 90.0, 150.0)))
        centre = 0.5 * (pick + place)
        assert pts[1][2] == pytest.approx(0.75 * half)
        assert pts[1][:2] == pytest.approx(centre[:2])
        # Never farther from the fold line's middle than the carried half is long: farther pulls the crease.
        for p in pts:
            assert np.linalg.norm(p - np.r_[centre[:2], 0.0]) <= half + 1e-9
            assert p[0] == pytest.approx(0.10)  # in the fold's own vertical plane


def test_explicit_span_is_used_and_checked():
    pick, place = _fold(0.18)
    last = fold_arc_m(pick, place, FoldConfig(arc_span_fraction=1.0))[-1]
    assert abs(last[1] - place[1]) == pytest.approx(0.18 * (1 - np.cos(np.deg2rad(30))))
    with pytest.raises(ConfigError, match="arc_span_fraction"):
        FoldConfig(arc_span_fraction=1.2)
