"""Towel corners detected well inside the cloth are treated as undetected (towel_corners)."""
import numpy as np
import pytest

from kinematics.errors import ConfigError, PerceptionError
from perception.grasping.geometric import GeometricGraspConfig, GeometricGraspPolicy
from perception.grasping.towel_corners import drop_interior_corners
from perception.keypoints.base import Keypoint, KeypointSet


def _folded_corner_seen_at_the_crease():
    mask = np.zeros((480, 640), bool)
    mask[140:340, 200:460] = True
    vv, uu = np.mgrid[0:480, 0:640]
    mask &= ~((uu - 200) + (vv - 140) < 60)  # top-left corner turned under along a 45 deg crease
    # the detector marks the crease's inside as corner1, ~21 px from the nearest edge
    kps = KeypointSet("towel", (Keypoint("corner1", (245.0, 185.0), 0.8, True),
                                Keypoint("corner2", (459.0, 140.0), 0.9, True),
                                Keypoint("corner3", (459.0, 339.0), 0.9, True),
                                Keypoint("corner4", (200.0, 339.0), 0.9, True)))
    return mask, kps


def test_an_interior_corner_is_dropped_and_the_edge_ones_kept():
    mask, kps = _folded_corner_seen_at_the_crease()
    out = drop_interior_corners(kps, mask, 12.0)
    assert out.detected == ("corner2", "corner3", "corner4")
    assert drop_interior_corners(kps, mask, 30.0).detected == kps.detected
    shirt = KeypointSet("tshirt", (Keypoint("left_shoulder", (300.0, 240.0), 0.9, True),))
    assert drop_interior_corners(shirt, mask, 1.0) is shirt
    with pytest.raises(PerceptionError, match="bool"):
        drop_interior_corners(kps, mask.astype(np.uint8), 12.0)
    with pytest.raises(ConfigError, match="corner_max_inside_px"):
        GeometricGraspConfig(corner_max_inside_px=float("nan"))


def test_the_policy_pulls_the_crease_out_instead_of_trusting_the_interior_corner():
    mask, kps = _folded_corner_seen_at_the_crease()
    best = GeometricGraspPolicy().candidates(None, mask, "pick_place", keypoints=kps, k=3)[0]
    pick = np.array(best.center_px)
    place = pick + best.width_px * np.array([np.cos(best.angle_rad), np.sin(best.angle_rad)])
    assert np.linalg.norm(pick - [230.0, 170.0]) < 10
    assert np.linalg.norm(place - [200.0, 140.0]) < 10
    # Trusting the detection, no corner is missing and the best pull is an outward one elsewhere.
    trusting = GeometricGraspPolicy(GeometricGraspConfig(corner_max_inside_px=None))
    other = trusting.candidates(None, mask, "pick_place", keypoints=kps, k=3)[0]
    assert np.linalg.norm(np.array(other.center_px) - [230.0, 170.0]) > 20


def test_an_interior_corner_is_no_fling_grasp():
    mask, kps = _folded_corner_seen_at_the_crease()
    flings = GeometricGraspPolicy().candidates(None, mask, "fling", keypoints=kps, k=10)
    edge_ends = [np.array(a.center_px) + s * a.width_px / 2 * np.array([np.cos(a.angle_rad), np.sin(a.angle_rad)])
                 for a in flings if a.width_px is not None for s in (-1, 1)]
    assert edge_ends and all(np.linalg.norm(e - [245.0, 185.0]) > 15 for e in edge_ends)
