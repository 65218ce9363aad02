import numpy as np
import pytest

from kinematics.errors import ConfigError, PerceptionError
from perception.grasping.geometric import GeometricGraspConfig, GeometricGraspPolicy, line_grasp_pixels
from perception.keypoints.base import Keypoint, KeypointSet
from perception.keypoints.heuristic import HeuristicKeypointDetector
from perception.mask import FabricMasker
from perception.synthetic import (GarmentOutline, overhead_camera, render_flat_frame, towel_outline,
                                  tshirt_outline)


def _scene(outline):
    cam = overhead_camera()
    frame = render_flat_frame(cam, [outline])
    return frame, FabricMasker().mask(frame)


def _on(mask, p):
    return bool(mask[int(round(p[1])), int(round(p[0]))])


def test_fling_first_candidate_is_the_principal_axis_and_grasps_lie_on_cloth():
    frame, mask = _scene(towel_outline(0.6, 0.3).placed(np.deg2rad(30)))
    acts = GeometricGraspPolicy().candidates(frame, mask, "fling", k=5)
    assert len(acts) == 5
    assert [a.value for a in acts] == sorted((a.value for a in acts), reverse=True)
    # the long side is at 30 deg counter-clockwise in the world = -30 deg in the image (v down)
    assert abs(((acts[0].angle_rad - np.deg2rad(-30)) + np.pi / 2) % np.pi - np.pi / 2) < np.deg2rad(2)
    assert acts[0].width_px is None
    for a in acts:
        p1, p2 = line_grasp_pixels(a, mask, inset_px=4)
        assert _on(mask, p1) and _on(mask, p2)
    # the principal-axis grasps span the long side (0.6 m = 300 px at 1.2 m / 600 px)
    p1, p2 = line_grasp_pixels(acts[0], mask)
    assert np.linalg.norm(p2 - p1) == pytest.approx(300, abs=6)


def test_reachability_image_filters_candidates():
    frame, mask = _scene(towel_outline(0.5, 0.4))
    only_left = np.zeros_like(mask)
    only_left[:, :300] = True  # nothing right of u = 300 (the centre is at 320) is reachable
    acts = GeometricGraspPolicy(reachable=only_left).candidates(frame, mask, "pick_place", k=10)
    assert acts and all(a.center_px[0] < 300 for a in acts)
    assert all(a.center_px[0] + a.width_px * np.cos(a.angle_rad) < 300 for a in acts)
    # a fling needs both extremes reachable: none of the lines through the centre qualify
    assert GeometricGraspPolicy(reachable=only_left).candidates(frame, mask, "fling") == []


def test_reachability_callable_is_used():
    frame, mask = _scene(towel_outline(0.5, 0.4))
    calls = []

    def reach(uv):
        calls.append(len(uv))
        return uv[:, 1] > 200  # the lower part of the image only

    acts = GeometricGraspPolicy(reachable=reach).candidates(frame, mask, "pick_place", k=10)
    assert calls and acts and all(a.center_px[1] > 200 for a in acts)


def test_pick_place_picks_the_farthest_point_and_pulls_outward():
    # an L shape: the far end of the long arm is the farthest point from the centroid
    poly = np.array([[-0.3, 0.1], [0.3, 0.1], [0.3, -0.0], [-0.2, 0.0], [-0.2, -0.2], [-0.3, -0.2]])
    frame, mask = _scene(GarmentOutline("towel", poly))
    best = GeometricGraspPolicy().candidates(frame, mask, "pick_place", k=3)[0]
    vs, us = np.nonzero(mask)
    c = np.array([us.mean(), vs.mean()])
    pick = np.array(best.center_px)
    assert _on(mask, pick)
    assert pick[0] > c[0] + 100  # the right end of the long arm
    out = pick - c
    assert np.dot(out / np.linalg.norm(out), [np.cos(best.angle_rad), np.sin(best.angle_rad)]) > 0.99


def test_pick_drag_pulls_the_side_with_the_tucked_sleeve():
    frame, mask = _scene(tshirt_outline())
    ks = HeuristicKeypointDetector().detect(frame, mask, "tshirt")
    # pretend the right sleeve was not found (tucked): keep everything else
    kps = tuple(Keypoint(k.name, k.uv_px, k.confidence, k.visible and k.name != "right_sleeve") for k in ks.keypoints)
    acts = GeometricGraspPolicy().candidates(frame, mask, "pick_drag", KeypointSet("tshirt", kps), k=3)
    best = acts[0]
    hold, drag = line_grasp_pixels(best)
    assert _on(mask, hold) and _on(mask, drag)
    right_shoulder = ks.uv("right_shoulder")
    # dragged toward the right shoulder's side (image left for a face-up shirt), away from the centre
    assert drag[0] < hold[0] and np.linalg.norm(drag - right_shoulder) < np.linalg.norm(hold - right_shoulder)


def test_no_valid_action_returns_empty_list():
    frame, mask = _scene(towel_outline(0.05, 0.05))  # 25 px wide: narrower than any fling width
    assert GeometricGraspPolicy().candidates(frame, mask, "fling") == []


def test_bad_inputs_raise():
    frame, mask = _scene(towel_outline())
    pol = GeometricGraspPolicy()
    with pytest.raises(PerceptionError, match="primitive"):
        pol.candidates(frame, mask, "throw")
    with pytest.raises(PerceptionError):
        pol.candidates(frame, np.zeros_like(mask), "fling")
    with pytest.raises(PerceptionError, match="does not match"):
        pol.candidates(frame, mask[:100], "fling")
    with pytest.raises(ConfigError):
        GeometricGraspPolicy(reachable=np.zeros((4, 4), float))
    with pytest.raises(ConfigError):
        GeometricGraspConfig(pull_px=0)
