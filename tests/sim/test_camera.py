import numpy as np
import pybullet as p
import pytest

from kinematics.errors import ConfigError
from sim.camera import CameraSpec
from sim.errors import UnknownName


def _marker(world, pos, radius=0.01):
    vis = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=[1, 1, 0, 1], physicsClientId=world.client)
    return p.createMultiBody(0, -1, vis, basePosition=list(pos), physicsClientId=world.client)


def test_overhead_intrinsics_like_a_d435i(towel_world):
    cam = towel_world.camera("overhead")
    assert (cam.width_px, cam.height_px) == (640, 480)
    assert 550 < cam.fx_px < 680 and cam.fx_px == cam.fy_px
    np.testing.assert_allclose(cam.world_from_camera[:3, 2], [0, 0, -1], atol=1e-9)  # looks down
    frame = towel_world.capture("overhead")
    assert frame.rgb.shape == (480, 640, 3) and frame.depth_m.shape == (480, 640)
    assert frame.segmentation is not None and towel_world.cloth_body_id in np.unique(frame.segmentation)


@pytest.mark.parametrize("camera", ["overhead", "front"])
def test_marker_deprojection_round_trip_under_5mm(towel_world, camera):
    cam = towel_world.camera(camera)
    r = 0.008
    for pos in ([0.2, 0.1, 0.1], [-0.3, -0.25, 0.02], [0.05, 0.15, 0.4]):
        body = _marker(towel_world, pos, r)
        try:
            frame = towel_world.capture(camera)
        finally:
            p.removeBody(body, physicsClientId=towel_world.client)
        vs, us = np.nonzero(frame.segmentation == body)
        assert len(us) > 5, f"marker at {pos} not seen by {camera}"
        uv = np.array([[us.mean(), vs.mean()]])
        # Depth of the nearest rendered point of the sphere, pushed back to its centre.
        d = frame.depth_m[vs, us].min() + r * 0.9
        back = cam.deproject(uv, [d])[0]
        assert np.linalg.norm(back - pos) < 0.005, (camera, pos, back)
        np.testing.assert_allclose(cam.project([pos])[0], uv[0], atol=1.0)


def test_table_pixels_deproject_onto_the_table_plane(towel_world):
    frame = towel_world.capture("overhead")
    cam = frame.camera
    rng = np.random.default_rng(0)
    vs, us = np.nonzero(frame.segmentation == towel_world.table_id)
    pick = rng.choice(len(us), 200, replace=False)
    uv = np.stack([us[pick], vs[pick]], axis=1).astype(float)
    pts = cam.deproject(uv, frame.depth_m[vs[pick], us[pick]])
    assert np.max(np.abs(pts[:, 2])) < 0.002
    np.testing.assert_allclose(cam.pixel_ray_to_plane(uv, 0.0), pts, atol=0.003)
    np.testing.assert_allclose(cam.project(pts), uv, atol=1e-6)


def test_unknown_camera_names_the_valid_ones(towel_world):
    with pytest.raises(UnknownName, match="overhead"):
        towel_world.capture("side")
    with pytest.raises(UnknownName):
        towel_world.camera("side")


def test_bad_camera_spec_raises():
    with pytest.raises(ConfigError):
        CameraSpec("x", eye_m=(0, 0, 1), target_m=(0, 0, 0), up=(0, 0, 1))
    with pytest.raises(ConfigError):
        CameraSpec("x", focal_px=0)
