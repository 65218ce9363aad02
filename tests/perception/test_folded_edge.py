"""perception.grasping.folded_edge on synthetic towels: a strip folded back along a short edge is
diagnosed from the outline against the flat capture, and flung by its short edges."""
import numpy as np
import pytest

from kinematics.errors import ConfigError
from perception.grasping.folded_edge import FoldedEdgeConfig, FoldedEdgeDetector, flat_sides_m
from perception.registration import FlatTemplate, mask_points_m
from perception.synthetic import GarmentOutline, overhead_camera, render_flat_frame, towel_outline

W, H = 0.25, 0.2  # half sides of the 0.5 x 0.4 m towel


def _template(cam):
    flat = render_flat_frame(cam, [towel_outline()])
    return FlatTemplate("towel", {}, outline_m=mask_points_m(flat.rgb[..., 0] > 150, cam))


def _rect(x0, x1, y0, y1):
    return GarmentOutline("towel", np.array([[x0, y1], [x1, y1], [x1, y0], [x0, y0]]))


def _short_edge_strip(strip_m=0.05, angle=0.0):
    """The towel with its right short edge's strip folded back on top (the layers' outline)."""
    fold = W - strip_m
    rest, flap = _rect(-W, fold, -H, H), _rect(fold - strip_m, fold, -H, H)
    return [rest.placed(angle), flap.placed(angle)]


def _frame_mask(cam, outlines):
    frame = render_flat_frame(cam, outlines)
    return frame, frame.rgb[..., 0] > 150


def test_flat_sides_come_from_the_flat_capture():
    long_m, short_m = flat_sides_m(_template(overhead_camera()))
    assert long_m == pytest.approx(0.5, abs=0.006) and short_m == pytest.approx(0.4, abs=0.006)


@pytest.mark.parametrize("angle", [0.0, 0.4])
def test_a_flat_towel_is_not_diagnosed(angle):
    cam = overhead_camera()
    frame, mask = _frame_mask(cam, [towel_outline().placed(angle, (0.02, -0.03))])
    det = FoldedEdgeDetector(_template(cam))
    assert det.diagnose(frame, mask) is None
    assert det.fling_candidates(frame, mask) == []


@pytest.mark.parametrize("angle", [0.0, 0.5])
def test_a_strip_folded_back_along_a_short_edge_is_flung_by_the_short_edges(angle):
    cam = overhead_camera()
    frame, mask = _frame_mask(cam, _short_edge_strip(0.05, angle))
    det = FoldedEdgeDetector(_template(cam))
    found = det.diagnose(frame, mask)
    assert found is not None and found.edge == "short" and found.shortfall_m == pytest.approx(0.05, abs=0.01)
    acts = det.fling_candidates(frame, mask)
    assert len(acts) == 2 and all(a.primitive == "fling" for a in acts)
    short_dir = np.array([-np.sin(angle), np.cos(angle)])  # the short edges run along the towel's y
    short_dir_px = np.array([short_dir[0], -short_dir[1]])  # image v points down
    for a in acts:
        d = np.array([np.cos(a.angle_rad), np.sin(a.angle_rad)])
        assert abs(abs(d @ short_dir_px) - 1) < 0.01  # each fling holds one short edge
        assert a.width_px == pytest.approx(0.4 * 500, rel=0.06)
        ends = [np.array(a.center_px) + s * a.width_px / 2 * d for s in (-1, 1)]
        assert all(mask[int(round(p[1])), int(round(p[0]))] for p in ends)  # grasps on cloth
    centres = [np.array(a.center_px) for a in acts]
    assert np.linalg.norm(centres[0] - centres[1]) == pytest.approx(0.45 * 500, rel=0.06)


def test_the_edge_the_last_fling_held_comes_first():
    cam = overhead_camera()
    frame, mask = _frame_mask(cam, _short_edge_strip(0.05))
    det = FoldedEdgeDetector(_template(cam))
    left = cam.project([[-W, 0.0, 0.0]])[0]  # the unfolded edge
    right = cam.project([[W - 0.05, 0.0, 0.0]])[0]  # the fold line
    for held, first in ((left, left), (right, right)):
        acts = det.fling_candidates(frame, mask, last_fling_px=tuple(held))
        assert np.linalg.norm(np.array(acts[0].center_px) - first) < 10
        assert acts[0].value > acts[1].value


def test_a_strip_along_a_long_edge_is_flung_by_the_long_edges():
    cam = overhead_camera()
    long_strip = [_rect(-W, W, -H, H - 0.04), _rect(-W, W, H - 0.08, H - 0.04)]
    frame, mask = _frame_mask(cam, long_strip)
    found = FoldedEdgeDetector(_template(cam)).diagnose(frame, mask)
    assert found is not None and found.edge == "long" and found.shortfall_m == pytest.approx(0.04, abs=0.01)
    acts = FoldedEdgeDetector(_template(cam)).fling_candidates(frame, mask)
    for a in acts:  # horizontal lines 0.5 m wide
        assert abs(np.sin(a.angle_rad)) < 0.01 and a.width_px == pytest.approx(0.5 * 500, rel=0.06)
    assert FoldedEdgeDetector(_template(cam), FoldedEdgeConfig(long_edges=False)).diagnose(frame, mask) is None
    short = _frame_mask(cam, _short_edge_strip(0.05))
    assert FoldedEdgeDetector(_template(cam), FoldedEdgeConfig(short_edges=False)).diagnose(*short) is None


def test_a_corner_turned_under_or_a_pile_is_not_diagnosed():
    cam = overhead_camera()
    det = FoldedEdgeDetector(_template(cam))
    both_short = [_rect(-W + 0.04, W, -H, H - 0.04)]  # both sides short: not one strip
    assert det.diagnose(*_frame_mask(cam, both_short)) is None
    # an L-shaped outline fills too little of its rectangle, whatever its sides
    pile = [GarmentOutline("towel", np.array([[-W, H], [0.0, H], [0.0, 0.0], [W - 0.05, 0.0], [W - 0.05, -H],
                                              [-W, -H]]))]
    assert det.diagnose(*_frame_mask(cam, pile)) is None


def test_off_for_other_fabrics_and_when_disabled():
    cam = overhead_camera()
    frame, mask = _frame_mask(cam, _short_edge_strip(0.05))
    shirt = FlatTemplate("tshirt", {}, outline_m=_template(cam).outline_m)
    assert FoldedEdgeDetector(shirt).diagnose(frame, mask) is None
    assert FoldedEdgeDetector(_template(cam), FoldedEdgeConfig(enabled=False)).diagnose(frame, mask) is None


@pytest.mark.parametrize("kw", [dict(min_rectangularity=0.0), dict(min_shortfall_m=0.0), dict(max_flings_in_row=0)])
def test_bad_config_is_refused(kw):
    with pytest.raises(ConfigError):
        FoldedEdgeConfig(**kw)


def _partial_long_edge_strip(depth_m=0.05, reach_m=0.3, angle=0.0):
    """The towel's outline with a strip folded back along the left part of its lower long edge:
    ``depth_m`` deep at the left short edge, tapering to nothing ``reach_m`` along the edge."""
    outline = np.array([[-W, H], [W, H], [W, -H], [-W + reach_m, -H], [-W, -H + depth_m]])
    return [GarmentOutline("towel", outline).placed(angle)]


@pytest.mark.parametrize("angle", [0.0, 0.4])
def test_a_strip_along_part_of_an_edge_is_flung_by_the_opposite_edge_only(angle):
    cam = overhead_camera()
    frame, mask = _frame_mask(cam, _partial_long_edge_strip(angle=angle))
    det = FoldedEdgeDetector(_template(cam))
    found = det.diagnose(frame, mask)
    assert found is not None and found.edge == "long" and found.folded == 1
    assert 0.03 < found.shortfall_m < 0.06  # the wedge's depth at its deep end
    lower = cam.project([[np.sin(angle) * H, -np.cos(angle) * H, 0.0]])[0]  # the folded edge's midpoint
    assert np.linalg.norm(found.edges_px[1].mean(axis=0) - lower) < 15
    acts = det.fling_candidates(frame, mask)
    assert len(acts) == 1
    upper = cam.project([[-np.sin(angle) * H, np.cos(angle) * H, 0.0]])[0]
    assert np.linalg.norm(np.array(acts[0].center_px) - upper) < 15  # held by the unfolded long edge


def test_a_corner_turned_under_is_not_a_partial_strip():
    cam = overhead_camera()
    outline = np.array([[-W, H], [W, H], [W, -H], [-W + 0.14, -H], [-W, -H + 0.14]])
    frame, mask = _frame_mask(cam, [GarmentOutline("towel", outline)])
    assert FoldedEdgeDetector(_template(cam)).diagnose(frame, mask) is None


def test_partial_strips_are_diagnosed_along_the_edges_named_only():
    cam = overhead_camera()
    frame, mask = _frame_mask(cam, _partial_long_edge_strip())
    det = FoldedEdgeDetector(_template(cam), FoldedEdgeConfig(partial_strips=()))
    assert det.diagnose(frame, mask) is None
    assert FoldedEdgeDetector(_template(cam), FoldedEdgeConfig(partial_strips=("short",))).diagnose(frame, mask) is None
    with pytest.raises(ConfigError, match="partial_strips"):
        FoldedEdgeConfig(partial_strips=("diagonal",))
