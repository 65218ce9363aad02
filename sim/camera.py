"""Simulated RGB-D cameras: a pinhole model consistent with pybullet's OpenGL matrices, and rendering.

The intrinsics default to a RealSense D435i colour stream at 640 x 480 (fx = fy ~ 615 px, principal
point at the image centre). pybullet's depth buffer is non-linear in [0, 1]; it is converted to
camera-z metres, which is what ``PinholeCamera.deproject`` takes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from kinematics.camera import PinholeCamera, RGBDFrame
from kinematics.errors import ConfigError


@dataclass(frozen=True)
class CameraSpec:
    """Where a camera is and what it sees. ``up`` is the world direction that appears as image-up."""

    name: str
    eye_m: tuple = (0.0, 0.0, 1.2)
    target_m: tuple = (0.0, 0.0, 0.0)
    up: tuple = (0.0, 1.0, 0.0)
    width_px: int = 640
    height_px: int = 480
    focal_px: float = 615.0
    near_m: float = 0.05
    far_m: float = 4.0

    def __post_init__(self):
        if self.width_px <= 0 or self.height_px <= 0 or self.focal_px <= 0:
            raise ConfigError(f"camera {self.name}: size and focal length must be positive")
        if not 0 < self.near_m < self.far_m:
            raise ConfigError(f"camera {self.name}: need 0 < near_m < far_m")
        f = np.subtract(self.target_m, self.eye_m)
        if np.linalg.norm(f) < 1e-6 or np.linalg.norm(np.cross(f, self.up)) < 1e-6:
            raise ConfigError(f"camera {self.name}: target must differ from eye and not lie along up")


def overhead_spec(height_m: float = 1.2) -> CameraSpec:
    """Straight down over the workspace centre; image right = world +x, image up = world +y."""
    return CameraSpec("overhead", eye_m=(0.0, 0.0, height_m), target_m=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))


def front_spec() -> CameraSpec:
    """In front of the arms (world -y side), looking at the fling zone between them."""
    return CameraSpec("front", eye_m=(0.0, -1.4, 0.55), target_m=(0.0, 0.0, 0.45), up=(0.0, 0.0, 1.0))


class SimCamera:
    """Renders ``spec`` from one pybullet client; ``model`` is its pinhole geometry."""

    def __init__(self, client: int, spec: CameraSpec):
        self.client = client
        self.spec = spec
        eye, target = np.asarray(spec.eye_m, float), np.asarray(spec.target_m, float)
        fwd = (target - eye) / np.linalg.norm(target - eye)
        right = np.cross(fwd, spec.up)
        right /= np.linalg.norm(right)
        true_up = np.cross(right, fwd)
        world_from_cam = np.eye(4)
        # OpenCV camera axes: x right, y down, z forward.
        world_from_cam[:3, 0], world_from_cam[:3, 1], world_from_cam[:3, 2] = right, -true_up, fwd
        world_from_cam[:3, 3] = eye
        # Pixel index (i, j) is centred at (u, v) = (i, j). TinyRenderer puts the optical axis on
        # column W/2 but on row H/2 - 1 (measured with markers: rows land one pixel higher than the
        # OpenGL matrices predict), so cy carries that offset.
        self.model = PinholeCamera(spec.width_px, spec.height_px, spec.focal_px, spec.focal_px,
                                   spec.width_px / 2.0, spec.height_px / 2.0 - 1.0, world_from_cam)
        fov_deg = math.degrees(2 * math.atan(spec.height_px / 2.0 / spec.focal_px))
        self._view = p.computeViewMatrix(list(eye), list(target), list(spec.up), physicsClientId=client)
        self._proj = p.computeProjectionMatrixFOV(fov_deg, spec.width_px / spec.height_px, spec.near_m,
                                                  spec.far_m, physicsClientId=client)

    def render(self, time_s: float = 0.0) -> RGBDFrame:
        s = self.spec
        # TinyRenderer draws soft bodies in DIRECT mode (the OpenGL path needs a GUI).
        _, _, rgba, depth_buf, seg = p.getCameraImage(
            s.width_px, s.height_px, viewMatrix=self._view, projectionMatrix=self._proj,
            renderer=p.ER_TINY_RENDERER, physicsClientId=self.client)
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(s.height_px, s.width_px, 4)
        d = np.asarray(depth_buf, dtype=float).reshape(s.height_px, s.width_px)
        depth_m = s.far_m * s.near_m / (s.far_m - (s.far_m - s.near_m) * d)
        # Without the object-and-link flag the segmentation holds body ids (-1 background).
        seg = np.asarray(seg, dtype=np.int64).reshape(s.height_px, s.width_px)
        return RGBDFrame(np.ascontiguousarray(rgba[:, :, :3]), depth_m, self.model, time_s, seg)
