import numpy as np
import pytest

from kinematics.errors import FabricFoldError, PerceptionError
from skills.geometry import (GraspGeometryConfig, assign_arms, depth_at_px, grasp_point_m, line_grasp_pixels,
                             mask_centroid_px, mask_extremes_on_line, place_point_m, resolve_line_grasp)
from skills.params import LineGraspParams
from skills_testkit import flat_frame, overhead_camera, rect_mask

BASES = {"left": np.array([-0.6, 0.0, 0.0]), "right": np.array([0.6, 0.0, 0.0])}


def test_grasp_point_deprojects_to_the_seen_cloth_point():
    cam = overhead_camera()
    target = np.array([0.12, -0.08, 0.03])
    uv = cam.project(target[None])[0]
    mask = np.zeros((480, 640), bool)
    r, c = int(round(uv[1])), int(round(uv[0]))
    mask[r - 5:r + 6, c - 5:c + 6] = True
    frame = flat_frame(0.03, mask)
    cfg = GraspGeometryConfig(grasp_depth_m=0.004)
    p = grasp_point_m(frame, uv, cfg)
    assert np.allclose(p[:2], target[:2], atol=2e-3)
    assert p[2] == pytest.approx(0.03 - 0.004, abs=1e-6)


def test_grasp_point_never_goes_below_the_minimum_tool_height():
    frame = flat_frame()
    p = grasp_point_m(frame, (320, 240), GraspGeometryConfig(grasp_depth_m=0.01, min_tool_height_m=0.006))
    assert p[2] == pytest.approx(0.006)


def test_depth_ignores_invalid_pixels_and_fails_when_none_valid():
    frame = flat_frame()
    frame.depth_m[238:243, 318:323] = np.nan
    frame.depth_m[240, 320] = 0.9
    assert depth_at_px(frame, (320, 240), 2) == pytest.approx(0.9)
    frame.depth_m[240, 320] = np.nan
    with pytest.raises(PerceptionError, match="no valid depth"):
        depth_at_px(frame, (320, 240), 2)


@pytest.mark.parametrize("px", [(-1, 10), (10, 480), (np.nan, 3), (1, 2, 3)])
def test_bad_pixels_raise_a_perception_error(px):
    with pytest.raises(PerceptionError):
        grasp_point_m(flat_frame(), px)


def test_place_point_is_on_the_table_plane_at_the_height_asked():
    cam = overhead_camera()
    uv = cam.project(np.array([[0.2, 0.1, 0.0]]))[0]
    p = place_point_m(flat_frame(), uv, 0.05)
    assert np.allclose(p, [0.2, 0.1, 0.05], atol=1e-9)


def test_line_pixels_with_a_width_are_centred_on_c_along_theta():
    a, b = line_grasp_pixels(LineGraspParams((300, 200), np.pi / 2, width_px=100))
    assert np.allclose(a, [300, 150]) and np.allclose(b, [300, 250])


def test_line_pixels_without_width_use_the_mask_extremes_inset():
    mask = rect_mask(200, 401, 100, 300)  # columns 200..400
    cfg = GraspGeometryConfig(extreme_inset_px=3.0)
    a, b = line_grasp_pixels(LineGraspParams((250, 200), 0.0, None), mask, cfg)
    assert a == pytest.approx([203, 200], abs=0.6) and b == pytest.approx([397, 200], abs=0.6)


def test_mask_extremes_on_a_diagonal_line():
    mask = rect_mask(200, 401, 100, 301)
    a, b = mask_extremes_on_line(mask, (300, 200), np.pi / 4, GraspGeometryConfig(extreme_inset_px=0.0))
    assert a == pytest.approx([200, 100], abs=1.0) and b == pytest.approx([400, 300], abs=1.0)


def test_line_without_width_needs_a_mask_and_cloth_on_the_line():
    with pytest.raises(PerceptionError, match="no mask"):
        line_grasp_pixels(LineGraspParams((300, 200), 0.0, None))
    with pytest.raises(PerceptionError, match="no cloth pixel"):
        line_grasp_pixels(LineGraspParams((300, 20), 0.0, None), rect_mask(200, 400, 100, 300))
    with pytest.raises(PerceptionError, match="empty"):
        line_grasp_pixels(LineGraspParams((300, 200), 0.0, None), np.zeros((480, 640), bool))
    with pytest.raises(PerceptionError, match="positive"):
        line_grasp_pixels(LineGraspParams((300, 200), 0.0, -5.0))


def test_each_arm_takes_the_point_nearer_its_base():
    pts = np.array([[0.3, 0.1, 0.0], [-0.3, -0.1, 0.0]])
    assert assign_arms(pts, BASES) == {"left": 1, "right": 0}
    assert assign_arms(pts[::-1], BASES) == {"left": 0, "right": 1}


def test_resolve_line_grasp_gives_world_points_per_arm():
    cam = overhead_camera()
    mask = rect_mask(150, 491, 140, 340)
    frame = flat_frame(0.01, mask, cam)
    out = resolve_line_grasp(frame, LineGraspParams((320, 240), np.pi, None), mask, BASES)
    assert out["left"][1][0] < 0 < out["right"][1][0]
    left_u = out["left"][0][0]
    assert left_u == pytest.approx(153, abs=1)


def test_mask_shape_mismatch_is_reported():
    with pytest.raises(PerceptionError, match="does not match"):
        resolve_line_grasp(flat_frame(), LineGraspParams((320, 240), 0.0, None), np.ones((10, 10), bool), BASES)


def test_errors_are_fabricfold_errors():
    assert issubclass(PerceptionError, FabricFoldError)
    assert mask_centroid_px(rect_mask(100, 201, 50, 151)) == pytest.approx([150, 100])
