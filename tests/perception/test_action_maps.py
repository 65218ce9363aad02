import numpy as np
import pytest

from kinematics.errors import ConfigError, PerceptionError
from perception.grasping.action_maps import (ActionMapConfig, ViewIndex, action_pixels, best_actions, decode,
                                             graspable, make_views, valid_in_image, view_to_image)
from perception.grasping.base import PRIMITIVES

H, W = 480, 640


def _scene(u0=220, u1=460, v0=140, v1=330):
    rgb = np.zeros((H, W, 3), np.uint8)
    mask = np.zeros((H, W), bool)
    mask[v0:v1, u0:u1] = True
    rgb[mask] = (200, 60, 60)
    return rgb, mask


def _forward(views, n, uv):
    m = views.affines[n]
    return np.atleast_2d(uv) @ m[:, :2].T + m[:, 2]


@pytest.mark.parametrize("primitive", PRIMITIVES)
def test_decoded_action_maps_back_onto_the_view_pixel_and_its_offsets(primitive):
    cfg = ActionMapConfig()
    rgb, mask = _scene()
    views = make_views(rgb, mask, primitive, cfg)
    rng = np.random.default_rng(0)
    for _ in range(20):
        idx = ViewIndex(int(rng.integers(len(views.rotations_rad))), int(rng.integers(len(views.scales))),
                        int(rng.integers(16, 48)), int(rng.integers(16, 48)))
        act = decode(views, idx, cfg)
        n = views.flat_index(idx)
        assert np.allclose(_forward(views, n, act.center_px)[0], (idx.x_px, idx.y_px), atol=1e-6)
        assert act.angle_rad == pytest.approx(views.rotations_rad[idx.rotation])
        p1, p2 = action_pixels(act)
        q1, q2 = _forward(views, n, np.stack([p1, p2]))
        if primitive == "pick_place":
            # pick at the pixel, place place_offset_px further along the view's row
            assert np.allclose(q1, (idx.x_px, idx.y_px), atol=1e-6)
            assert np.allclose(q2, (idx.x_px + cfg.place_offset_px, idx.y_px), atol=1e-6)
        else:
            assert np.allclose(q1, (idx.x_px - cfg.grasp_offset_px, idx.y_px), atol=1e-6)
            assert np.allclose(q2, (idx.x_px + cfg.grasp_offset_px, idx.y_px), atol=1e-6)


def test_a_marked_image_pixel_appears_where_the_views_say_and_maps_back():
    cfg = ActionMapConfig()
    rgb, mask = _scene()
    target = np.array([300.0, 200.0])
    rgb[198:203, 298:303] = (0, 255, 0)  # a green 5 x 5 spot centred on the target
    views = make_views(rgb, mask, "pick_place", cfg)
    for n in range(0, len(views.images), 7):
        green = views.images[n, 1] - views.images[n, 0]
        if green.max() < 0.5:
            continue  # zoomed in so far the spot left this view
        y, x = np.unravel_index(np.argmax(green), green.shape)
        back = view_to_image(views, n, [[x, y]])[0]
        # one view pixel spans 1 / (k s) image pixels
        tol = 1.0 / (views.zoom * views.scales[n % len(views.scales)]) + 2.5
        assert np.linalg.norm(back - target) <= tol, (n, back)


def test_rotation_puts_the_line_at_theta_onto_the_view_row():
    cfg = ActionMapConfig()
    rgb, mask = _scene()
    views = make_views(rgb, mask, "fling", cfg)
    r = 3
    theta = views.rotations_rad[r]
    n = r * len(views.scales)
    a = np.array([320.0, 240.0])
    b = a + 50 * np.array([np.cos(theta), np.sin(theta)])
    qa, qb = _forward(views, n, np.stack([a, b]))
    assert qb[1] == pytest.approx(qa[1], abs=1e-9) and qb[0] > qa[0]


def test_invalid_pixels_are_never_chosen_even_with_the_highest_values():
    cfg = ActionMapConfig()
    rgb, mask = _scene()
    reachable = np.ones((H, W), bool)
    reachable[:, 340:] = False  # the right part of the cloth is out of reach
    for primitive in PRIMITIVES:
        views = make_views(rgb, mask, primitive, cfg, reachable)
        assert views.valid.any() and not views.valid.all()
        values = np.where(views.valid, 0.0, 100.0)  # invalid pixels look best
        found = best_actions(views, values, cfg, mask, reachable, k=10)
        assert found
        for act, idx in found:
            assert views.valid[views.flat_index(idx), idx.y_px, idx.x_px]
            assert act.value == 0.0
            assert valid_in_image(act, mask, reachable)
            p1, p2 = action_pixels(act)
            assert p1[0] < 340 and p2[0] < 340
            if primitive != "pick_place":
                assert mask[int(round(p1[1])), int(round(p1[0]))] and mask[int(round(p2[1])), int(round(p2[0]))]


def test_best_actions_follow_the_values():
    cfg = ActionMapConfig()
    rgb, mask = _scene()
    views = make_views(rgb, mask, "pick_drag", cfg)
    values = np.random.default_rng(1).random(views.valid.shape)
    found = best_actions(views, values, cfg, mask, None, k=5)
    scores = [a.value for a, _ in found]
    assert scores == sorted(scores, reverse=True)
    assert scores[0] == pytest.approx(values[views.valid].max())


def test_too_narrow_line_grasps_are_invalid():
    cfg = ActionMapConfig()
    rgb, mask = _scene(300, 340, 220, 260)  # a 40 px crumpled ball: every fling scale is too narrow
    views = make_views(rgb, mask, "fling", cfg)
    assert not views.valid.any()
    assert make_views(rgb, mask, "pick_place", cfg).valid.any()


def test_bad_inputs_raise_clear_errors():
    rgb, mask = _scene()
    with pytest.raises(ConfigError):
        ActionMapConfig(view_px=60)
    with pytest.raises(ConfigError):
        ActionMapConfig(scales=())
    with pytest.raises(PerceptionError, match="empty"):
        make_views(rgb, np.zeros_like(mask), "fling", ActionMapConfig())
    with pytest.raises(PerceptionError, match="unknown primitive"):
        make_views(rgb, mask, "throw", ActionMapConfig())
    with pytest.raises(PerceptionError, match="reachability"):
        make_views(rgb, mask, "fling", ActionMapConfig(), np.ones((10, 10), bool))
    views = make_views(rgb, mask, "fling", ActionMapConfig())
    with pytest.raises(PerceptionError, match="value maps"):
        best_actions(views, np.zeros((2, 64, 64)), ActionMapConfig(), mask, None, 1)


def test_grasps_keep_the_edge_inset_from_the_mask_border():
    cfg = ActionMapConfig(edge_inset_px=6)
    rgb, mask = _scene()
    views = make_views(rgb, mask, "pick_place", cfg)
    values = np.random.default_rng(2).random(views.valid.shape)
    found = best_actions(views, values, cfg, mask, None, k=30)
    assert len(found) == 30
    inner = graspable(mask, cfg)
    assert inner.sum() < mask.sum()
    for act, _ in found:
        u, v = (int(round(c)) for c in act.center_px)
        assert inner[v, u], act.center_px


def test_specks_far_from_the_cloth_do_not_widen_the_views():
    from perception.grasping.action_maps import view_frame

    cfg = ActionMapConfig()
    _, mask = _scene(250, 350, 200, 280)
    centre, zoom = view_frame(mask, cfg)
    specked = mask.copy()
    specked[230:240, 50:55] = specked[230:240, 580:585] = True  # two fingertips at the image sides
    centre2, zoom2 = view_frame(specked, cfg)
    assert np.allclose(centre, centre2) and zoom == pytest.approx(zoom2)
    assert zoom == pytest.approx(cfg.view_px / (100 * cfg.margin))
