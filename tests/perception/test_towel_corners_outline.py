import numpy as np

from perception.grasping.towel_corners import complete_from_outline, outline_corners
from perception.keypoints.base import Keypoint, KeypointSet

H, W = 240, 320


def _rect():
    m = np.zeros((H, W), bool)
    m[60:180, 80:260] = True
    return m


def _kps(**uv):
    names = ("corner1", "corner2", "corner3", "corner4")
    return KeypointSet("towel", tuple(Keypoint(n, uv.get(n, (0.0, 0.0)), 0.9, n in uv) for n in names))


def test_two_missing_corners_come_from_the_outline():
    kps = _kps(corner1=(82.0, 62.0), corner4=(81.0, 177.0))
    done, filled = complete_from_outline(kps, _rect(), 0.85, 15.0)
    assert filled == ("corner2", "corner3")
    assert done.detected == ("corner1", "corner2", "corner3", "corner4")
    assert np.allclose(done.uv("corner2"), (259, 60), atol=1) and np.allclose(done.uv("corner3"), (259, 179), atol=1)
    assert np.allclose(done.uv("corner1"), (82, 62))  # detected corners are kept as detected
    assert done.get("corner2").confidence < 0.9


def test_no_completion_when_the_detection_disagrees_or_one_corner_or_a_pile():
    rect = _rect()
    # a detected corner 40 px from the outline's corner of its name: not this rectangle's naming
    assert complete_from_outline(_kps(corner1=(122.0, 62.0), corner4=(81.0, 177.0)), rect, 0.85, 15.0)[1] == ()
    # one missing corner is the parallelogram's to infer (it checks for a corner turned under)
    three = _kps(corner1=(82.0, 62.0), corner2=(258.0, 61.0), corner4=(81.0, 177.0))
    assert complete_from_outline(three, rect, 0.85, 15.0) == (three, ())
    # fewer than two detected
    assert complete_from_outline(_kps(corner1=(82.0, 62.0)), rect, 0.85, 15.0)[1] == ()
    yy, xx = np.mgrid[:H, :W]
    blob = ((xx - 160) ** 2 / 70 ** 2 + (yy - 120) ** 2 / 50 ** 2) < 1
    assert complete_from_outline(_kps(corner1=(100.0, 80.0), corner4=(100.0, 160.0)), blob, 0.85, 15.0)[1] == ()


def test_a_missing_corner_turned_under_is_not_filled():
    rect = _rect()
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    cut = rect & ~((u - 259) + (v - 179) > -50)  # corner3's triangle folded away
    assert outline_corners(cut, 0.85) is not None  # still nearly a rectangle
    kps = _kps(corner1=(82.0, 62.0), corner4=(81.0, 177.0))
    assert complete_from_outline(kps, cut, 0.85, 15.0)[1] == ()


def test_other_fabrics_are_returned_unchanged():
    kps = KeypointSet("tshirt", (Keypoint("left_shoulder", (1.0, 2.0), 0.9, True),))
    assert complete_from_outline(kps, _rect(), 0.85, 15.0) == (kps, ())
