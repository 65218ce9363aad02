import numpy as np
import pytest

from kinematics.errors import PerceptionError
from perception.keypoints.heuristic import HeuristicKeypointDetector
from perception.keypoints.ordering import order_towel_corners
from perception.mask import FabricMasker
from perception.synthetic import (GarmentOutline, keypoints_px, overhead_camera, render_flat_frame,
                                  towel_outline, tshirt_outline)


def _detect(outline, fabric):
    cam = overhead_camera()
    frame = render_flat_frame(cam, [outline])
    return HeuristicKeypointDetector().detect(frame, FabricMasker().mask(frame), fabric), cam


@pytest.mark.parametrize("angle_deg", [0, 18, 54, 100, 162])
def test_towel_corners_of_rotated_rectangle(angle_deg):
    towel = towel_outline(0.5, 0.35).placed(np.deg2rad(angle_deg), (0.03, -0.02))
    ks, cam = _detect(towel, "towel")
    truth = order_towel_corners(np.array(list(keypoints_px(cam, towel).values())))
    assert ks.detected == ("corner1", "corner2", "corner3", "corner4")
    for name, gt in zip(("corner1", "corner2", "corner3", "corner4"), truth):
        assert np.linalg.norm(ks.uv(name) - gt) < 2.5


def test_towel_order_is_clockwise_from_top_left():
    ks, _ = _detect(towel_outline(0.5, 0.35), "towel")
    c1, c2, c3, c4 = (ks.uv(f"corner{i}") for i in range(1, 5))
    assert c1[0] < c2[0] and abs(c1[1] - c2[1]) < 2  # top edge, left to right
    assert c3[1] > c2[1] and c4[0] < c3[0]  # then down the right side and back along the bottom


def test_towel_folded_to_a_triangle_is_not_four_corners():
    tri = GarmentOutline("towel", np.array([[-0.25, 0.2], [0.25, 0.2], [0.25, -0.2]]))
    ks, _ = _detect(tri, "towel")
    assert len(ks.detected) < 4


@pytest.mark.parametrize("angle_deg", [0, 40, 90, 150, 210, 300])
def test_tshirt_keypoints_of_rotated_outline(angle_deg):
    shirt = tshirt_outline(sleeve_angle_rad=np.deg2rad(50)).placed(np.deg2rad(angle_deg), (0.02, 0.01))
    ks, cam = _detect(shirt, "tshirt")
    truth = keypoints_px(cam, shirt)
    assert set(ks.detected) == set(truth)
    for name, gt in truth.items():
        assert np.linalg.norm(ks.uv(name) - gt) < 7.0, name


def test_tshirt_left_is_image_right_with_neck_up():
    ks, _ = _detect(tshirt_outline(), "tshirt")
    assert ks.uv("left_shoulder")[0] > ks.uv("right_shoulder")[0]
    assert ks.uv("left_sleeve")[0] > ks.uv("right_sleeve")[0]


def test_tshirt_without_sleeves_reports_nothing_detected():
    ks, _ = _detect(towel_outline(0.38, 0.48), "tshirt")  # sleeves folded under: just the body
    assert ks.detected == ()
    assert all(0.0 <= k.confidence < 0.5 for k in ks.keypoints)


def test_bad_inputs_raise():
    det = HeuristicKeypointDetector()
    m = np.zeros((480, 640), bool)
    with pytest.raises(PerceptionError, match="fabric"):
        det.detect(None, m, "sock")
    with pytest.raises(PerceptionError, match="pixels"):
        det.detect(None, m, "towel")
