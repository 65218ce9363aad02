"""The geometric pick & place pulls a towel's one missing (folded) corner back out."""
import numpy as np

from perception.grasping.geometric import GeometricGraspPolicy
from perception.keypoints.base import Keypoint, KeypointSet


def _towel_with_folded_corner():
    mask = np.zeros((480, 640), bool)
    mask[140:340, 200:460] = True
    # the top-left corner folded under along a 45 deg crease
    vv, uu = np.mgrid[0:480, 0:640]
    mask &= ~((uu - 200) + (vv - 140) < 60)
    kps = KeypointSet("towel", (Keypoint("corner1", (200.0, 140.0), 0.1, False),
                                Keypoint("corner2", (459.0, 140.0), 0.9, True),
                                Keypoint("corner3", (459.0, 339.0), 0.9, True),
                                Keypoint("corner4", (200.0, 339.0), 0.9, True)))
    return mask, kps


def test_the_first_pick_place_pulls_the_fold_out_to_the_missing_corner():
    mask, kps = _towel_with_folded_corner()
    best = GeometricGraspPolicy().candidates(None, mask, "pick_place", keypoints=kps, k=3)[0]
    pick = np.array(best.center_px)
    place = pick + best.width_px * np.array([np.cos(best.angle_rad), np.sin(best.angle_rad)])
    assert mask[int(pick[1]), int(pick[0])]
    assert np.linalg.norm(pick - [230.0, 170.0]) < 10  # on the crease, nearest the lost corner
    assert np.linalg.norm(place - [200.0, 140.0]) < 10  # ... pulled out to (just past) where it belongs
    assert np.linalg.norm(place - [200.0, 140.0]) > 0


def test_without_a_missing_corner_the_outward_pulls_are_unchanged():
    mask, kps = _towel_with_folded_corner()
    all_found = KeypointSet("towel", tuple(Keypoint(k.name, k.uv_px, 0.9, True) for k in kps.keypoints))
    policy = GeometricGraspPolicy()
    assert policy.candidates(None, mask, "pick_place", keypoints=all_found, k=5) == \
        policy.candidates(None, mask, "pick_place", k=5)
