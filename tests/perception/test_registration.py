"""perception.registration on synthetic keypoints with known answers."""
import numpy as np
import pytest

from kinematics.errors import ConfigError
from perception.keypoints.base import Keypoint, KeypointSet
from perception.registration import FlatTemplate, fit_rigid_2d, part_offsets, register
from perception.synthetic import keypoints_px, overhead_camera, tshirt_outline


def _kps(camera, points_m: dict, hide=()) -> KeypointSet:
    out = []
    for name, p in points_m.items():
        uv = camera.project([[p[0], p[1], 0.0]])[0]
        out.append(Keypoint(name, (float(uv[0]), float(uv[1])), 0.9, name not in hide))
    return KeypointSet("tshirt", tuple(out))


def _template():
    flat = tshirt_outline()
    return flat, FlatTemplate("tshirt", {k: tuple(v) for k, v in flat.keypoints_m.items()})


def test_fit_rigid_recovers_a_known_rotation_and_translation():
    rng = np.random.default_rng(3)
    src = rng.normal(size=(5, 2))
    a = 0.7
    r = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    r_fit, t_fit = fit_rigid_2d(src, src @ r.T + [0.1, -0.2])
    assert np.allclose(r_fit, r, atol=1e-9) and np.allclose(t_fit, [0.1, -0.2], atol=1e-9)


def test_fit_rigid_never_reflects():
    src = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    r, _ = fit_rigid_2d(src, src * [-1.0, 1.0])  # a mirror image: the best rotation, not the mirror
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_a_moved_shirt_registers_and_its_parts_are_in_place():
    cam = overhead_camera()
    flat, template = _template()
    moved = flat.placed(0.4, (0.05, -0.03))
    reg = register(template, _kps(cam, moved.keypoints_m), cam)
    assert reg is not None and len(reg.anchors) == 4 and reg.rms_residual_m < 2e-3
    assert reg.angle_rad == pytest.approx(0.4, abs=0.01)
    assert max(o.offset_m for o in part_offsets(template, reg, _kps(cam, moved.keypoints_m), cam)) < 5e-3


def test_a_folded_sleeve_is_the_most_misplaced_part_and_its_target_is_the_flat_cuff():
    cam = overhead_camera()
    flat, template = _template()
    moved = flat.placed(-0.3, (0.02, 0.04))
    pts = dict(moved.keypoints_m)
    flat_cuff = pts["left_sleeve"].copy()
    # the cuff folded over the body: 0.8 of the way from the shoulder to the body centre
    centre = (pts["left_waist"] + pts["right_shoulder"]) / 2
    pts["left_sleeve"] = pts["left_shoulder"] + 0.8 * (centre - pts["left_shoulder"])
    kps = _kps(cam, pts)
    reg = register(template, kps, cam)
    offsets = part_offsets(template, reg, kps, cam)
    assert offsets[0].name == "left_sleeve" and offsets[0].offset_m > 0.2
    assert np.linalg.norm(offsets[0].target_m - flat_cuff) < 5e-3
    assert np.linalg.norm(offsets[0].target_px - keypoints_px(cam, moved)["left_sleeve"]) < 1.0


def test_a_displaced_anchor_is_left_out_of_the_fit():
    cam = overhead_camera()
    flat, template = _template()
    pts = dict(flat.keypoints_m)
    pts["left_waist"] = pts["left_waist"] + [-0.15, 0.12]  # corner turned in
    reg = register(template, _kps(cam, pts), cam)
    assert "left_waist" not in reg.anchors and len(reg.anchors) == 3 and reg.rms_residual_m < 2e-3


def test_fewer_than_two_anchors_give_no_registration():
    cam = overhead_camera()
    flat, template = _template()
    hide = ("left_shoulder", "right_shoulder", "left_waist")
    assert register(template, _kps(cam, flat.keypoints_m, hide=hide), cam) is None


def test_template_and_keypoints_must_be_the_same_fabric():
    cam = overhead_camera()
    _, template = _template()
    with pytest.raises(ConfigError):
        register(template, KeypointSet("towel", ()), cam)


# ---- outline registration ----

from perception.registration import mask_points_m, misplacements, register_outline  # noqa: E402
from perception.synthetic import GarmentOutline, render_flat_frame, towel_outline  # noqa: E402


def _mask(cam, outlines):
    return render_flat_frame(cam, outlines).rgb[..., 0] > 150


def test_the_flat_outline_registers_onto_a_moved_turned_towel_and_nothing_is_missing():
    cam = overhead_camera()
    flat = towel_outline()
    moved = flat.placed(0.6, (0.04, -0.05))
    reg = register_outline(mask_points_m(_mask(cam, [flat]), cam), mask_points_m(_mask(cam, [moved]), cam))
    assert reg.iou > 0.95
    assert misplacements(reg) == []


def test_a_corner_folded_over_is_a_flap_whose_tip_goes_back_to_the_corner():
    cam = overhead_camera()
    w, h = 0.25, 0.2
    corner = np.array([w, h])
    a, b = np.array([w - 0.16, h]), np.array([w, h - 0.16])  # the fold line cuts this corner off
    pentagon = np.array([[-w, h], a, b, [w, -h], [-w, -h]])
    # the corner reflected across the fold line a-b lands on the towel
    n = np.array([1.0, 1.0]) / np.sqrt(2)
    tip = corner - 2 * ((corner - a) @ n) * n
    scene = [GarmentOutline("towel", pentagon), GarmentOutline("towel", np.array([a, b, tip]))]
    reg = register_outline(mask_points_m(_mask(cam, [towel_outline()]), cam), mask_points_m(_mask(cam, scene), cam))
    (m, *_) = misplacements(reg)
    assert m.kind == "flap"
    assert np.linalg.norm(m.target_m - corner) < 0.03
    assert np.linalg.norm(m.pick_m - tip) < 0.05  # the far edge's centre, a little inside the tip


def test_a_part_rolled_up_along_its_edge_is_bunched_and_picked_at_the_edge():
    from perception.registration import mask_heights_m

    cam = overhead_camera()
    fold_y = -0.08  # the towel's bottom 12 cm rolled up into a ridge along y = fold_y
    rest = np.array([[-0.25, 0.2], [0.25, 0.2], [0.25, fold_y], [-0.25, fold_y]])
    ridge = np.array([[-0.25, fold_y + 0.03], [0.25, fold_y + 0.03], [0.25, fold_y], [-0.25, fold_y]])
    frame = render_flat_frame(cam, [GarmentOutline("towel", rest), GarmentOutline("towel", ridge)], height_m=0.008)
    mask = frame.rgb[..., 0] > 150
    reg = register_outline(mask_points_m(_mask(cam, [towel_outline()]), cam), mask_points_m(mask, cam),
                           now_heights_m=mask_heights_m(mask, frame.depth_m, cam))
    (m, *_) = misplacements(reg)
    assert m.kind == "bunched"
    assert abs(m.pick_m[1] - fold_y) < 0.04  # at the ridge, not reflected into the towel
    assert m.target_m[1] < fold_y - 0.08  # out where the rolled part belongs
