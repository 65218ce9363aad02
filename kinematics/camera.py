"""Pinhole camera model and the RGB-D frame type every layer passes around.

Geometry only: rendering lives in ``sim/`` (or a real camera driver).
Conventions: pixel (u, v) = (column, row), origin top-left; camera frame is OpenCV's
(x right, y down, z forward); ``world_from_camera`` maps camera-frame points to world.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import PerceptionError


@dataclass(frozen=True)
class PinholeCamera:
    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    world_from_camera: np.ndarray  # (4, 4)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx_px, 0, self.cx_px], [0, self.fy_px, self.cy_px], [0, 0, 1.0]])

    def project(self, points_world_m) -> np.ndarray:
        """World points (N, 3) -> pixels (N, 2) as float (u, v)."""
        p = np.atleast_2d(np.asarray(points_world_m, dtype=float))
        cam_from_world = np.linalg.inv(self.world_from_camera)
        pc = p @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
        z = pc[:, 2:3]
        return np.hstack([self.fx_px * pc[:, :1] / z + self.cx_px, self.fy_px * pc[:, 1:2] / z + self.cy_px])

    def depth_of(self, points_world_m) -> np.ndarray:
        """Camera-frame z (m) of world points (N, 3)."""
        p = np.atleast_2d(np.asarray(points_world_m, dtype=float))
        cam_from_world = np.linalg.inv(self.world_from_camera)
        return (p @ cam_from_world[:3, :3].T + cam_from_world[:3, 3])[:, 2]

    def deproject(self, pixels_uv, depth_m) -> np.ndarray:
        """Pixels (N, 2) with camera-z depths (N,) -> world points (N, 3)."""
        uv = np.atleast_2d(np.asarray(pixels_uv, dtype=float))
        d = np.atleast_1d(np.asarray(depth_m, dtype=float))
        if not np.all(np.isfinite(d)) or np.any(d <= 0):
            raise PerceptionError(f"depth must be finite and positive to deproject, got {d}")
        x = (uv[:, 0] - self.cx_px) / self.fx_px * d
        y = (uv[:, 1] - self.cy_px) / self.fy_px * d
        pc = np.stack([x, y, d], axis=1)
        return pc @ self.world_from_camera[:3, :3].T + self.world_from_camera[:3, 3]

    def pixel_ray_to_plane(self, pixels_uv, plane_z_m: float = 0.0) -> np.ndarray:
        """Intersect pixel rays with the horizontal plane z = plane_z_m (world). Returns (N, 3)."""
        uv = np.atleast_2d(np.asarray(pixels_uv, dtype=float))
        dirs_c = np.stack([(uv[:, 0] - self.cx_px) / self.fx_px, (uv[:, 1] - self.cy_px) / self.fy_px,
                           np.ones(len(uv))], axis=1)
        R, o = self.world_from_camera[:3, :3], self.world_from_camera[:3, 3]
        dirs_w = dirs_c @ R.T
        t = (plane_z_m - o[2]) / dirs_w[:, 2]
        return o + dirs_w * t[:, None]


@dataclass(frozen=True)
class RGBDFrame:
    """One capture: ``rgb`` (H, W, 3) uint8, ``depth_m`` (H, W) float camera-z in metres,
    optional ``segmentation`` (H, W) int (simulator only; perception must not rely on it)."""

    rgb: np.ndarray
    depth_m: np.ndarray
    camera: PinholeCamera
    time_s: float = 0.0
    segmentation: np.ndarray | None = None

    def __post_init__(self):
        h, w = self.camera.height_px, self.camera.width_px
        if self.rgb.shape != (h, w, 3):
            raise PerceptionError(f"rgb must be ({h}, {w}, 3), got {self.rgb.shape}")
        if self.depth_m.shape != (h, w):
            raise PerceptionError(f"depth must be ({h}, {w}), got {self.depth_m.shape}")
