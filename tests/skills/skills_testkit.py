"""Shared test scaffolding for the skills tests: an overhead camera and synthetic frames."""
from __future__ import annotations

import numpy as np

from kinematics.camera import PinholeCamera, RGBDFrame

CAM_HEIGHT_M = 1.2


def overhead_camera(height_m: float = CAM_HEIGHT_M) -> PinholeCamera:
    """Straight down over the origin: image right = world +x, image down = world -y."""
    w = np.eye(4)
    w[:3, :3] = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])
    w[:3, 3] = [0, 0, height_m]
    return PinholeCamera(640, 480, 615.0, 615.0, 320.0, 240.0, w)


def flat_frame(cloth_height_m: float = 0.01, mask=None, camera: PinholeCamera | None = None) -> RGBDFrame:
    """Table at z = 0; where ``mask`` is True the surface is ``cloth_height_m`` higher."""
    cam = camera or overhead_camera()
    depth = np.full((cam.height_px, cam.width_px), CAM_HEIGHT_M)
    if mask is not None:
        depth[mask] = CAM_HEIGHT_M - cloth_height_m
    return RGBDFrame(np.zeros((cam.height_px, cam.width_px, 3), np.uint8), depth, cam)


def rect_mask(u0: int, u1: int, v0: int, v1: int) -> np.ndarray:
    m = np.zeros((480, 640), bool)
    m[v0:v1, u0:u1] = True
    return m
