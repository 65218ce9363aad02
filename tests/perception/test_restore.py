"""perception.grasping.restore: the chosen targets on synthetic masks and keypoints."""
import numpy as np

from perception.grasping.restore import RestoreConfig, RestorePlanner
from perception.keypoints.base import Keypoint, KeypointSet
from perception.registration import FlatTemplate
from perception.synthetic import keypoints_px, overhead_camera, render_flat_frame, tshirt_outline
from perception.mask import check_mask


def _scene(fold_left: bool):
    cam = overhead_camera()
    flat = tshirt_outline()
    template = FlatTemplate("tshirt", {k: tuple(v) for k, v in flat.keypoints_m.items()})
    placed = flat.placed(0.25, (0.03, 0.02))
    frame = render_flat_frame(cam, [placed])
    mask = frame.rgb[..., 0] > 150
    pts = dict(placed.keypoints_m)
    if fold_left:
        centre = (pts["left_waist"] + pts["right_shoulder"]) / 2
        pts["left_sleeve"] = pts["left_shoulder"] + 0.8 * (centre - pts["left_shoulder"])
    kps = KeypointSet("tshirt", tuple(
        Keypoint(n, tuple(map(float, cam.project([[p[0], p[1], 0.0]])[0])), 0.9, True) for n, p in pts.items()))
    return frame, check_mask(mask), kps, template, keypoints_px(cam, placed)


def test_a_flat_shirt_needs_no_restore():
    frame, mask, kps, template, _ = _scene(fold_left=False)
    planner = RestorePlanner(template)
    assert planner.misplaced(frame, kps) == []
    assert planner.candidates(frame, mask, "pick_drag", kps) == []


def test_pick_place_carries_the_folded_cuff_to_its_flat_place():
    frame, mask, kps, template, flat_px = _scene(fold_left=True)
    both = RestoreConfig(primitives=("pick_place", "pick_drag"))
    (best, *_) = RestorePlanner(template, both).candidates(frame, mask, "pick_place", kps)
    pick = np.array(best.center_px)
    place = pick + best.width_px * np.array([np.cos(best.angle_rad), np.sin(best.angle_rad)])
    assert np.linalg.norm(pick - kps.uv("left_sleeve")) < 8.0
    assert np.linalg.norm(place - flat_px["left_sleeve"]) < 2.0
    assert mask[int(round(pick[1])), int(round(pick[0]))]


def test_pick_drag_pins_the_body_away_from_the_sleeve_and_drags_the_cuff_home():
    frame, mask, kps, template, flat_px = _scene(fold_left=True)
    (best, *_) = RestorePlanner(template).candidates(frame, mask, "pick_drag", kps)
    d = np.array([np.cos(best.angle_rad), np.sin(best.angle_rad)]) * best.width_px / 2
    hold, drag = np.array(best.center_px) - d, np.array(best.center_px) + d
    assert np.linalg.norm(drag - kps.uv("left_sleeve")) < 8.0
    assert np.linalg.norm(np.array(best.target_px) - flat_px["left_sleeve"]) < 2.0
    assert mask[int(round(hold[1])), int(round(hold[0]))]
    # the pin is on the body's far side from the folded sleeve, not on the sleeve lying over it
    sh, cuff = kps.uv("left_shoulder"), kps.uv("left_sleeve")
    t = np.clip(np.dot(hold - sh, cuff - sh) / np.dot(cuff - sh, cuff - sh), 0, 1)
    assert np.linalg.norm(sh + t * (cuff - sh) - hold) > 40.0


def test_fling_gets_no_restore_candidates():
    frame, mask, kps, template, _ = _scene(fold_left=True)
    assert RestorePlanner(template).candidates(frame, mask, "fling", kps) == []


def test_by_default_the_restore_only_drags():
    frame, mask, kps, template, _ = _scene(fold_left=True)
    assert RestorePlanner(template).candidates(frame, mask, "pick_place", kps) == []
    assert RestorePlanner(template).candidates(frame, mask, "pick_drag", kps)
