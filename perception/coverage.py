"""Fabric coverage, the paper's Eq. 1: cloth-mask pixels / flat-cloth pixels.

The denominator (the pixel count of the same cloth lying flat) comes from one of two references:

- ``from_flat_mask`` / ``from_flat_capture``: the pixel count of a capture of the flat cloth. This is
  Eq. 1 literally and what a real cell does once per garment; it cancels the camera's calibration
  error and any systematic mask bias (the same masker makes numerator and denominator).
- ``from_flat_area``: the garment's flat area (m^2) divided by the table-plane footprint of one
  pixel at the workspace centre. Needs no flat capture (handy when the garment was never laid
  flat in view), but inherits every calibration error and is exact only for a camera looking
  straight down (then every pixel's table footprint is the same); for a tilted camera the
  footprint varies across the image and the estimate is only valid near ``at_xy_m``.

Coverage is not clipped to 1: cloth raised above the table looks bigger to a perspective camera,
and hiding that would make the estimate silently wrong. ``FootprintCoverageEstimator`` removes that
bias instead: it weights every mask pixel by the horizontal area it sees at its measured depth
(``d^2 cos(alpha) / (fx fy cos(beta))``, alpha the ray's angle to the optical axis, beta to the
vertical), so a pile 5 cm high does not count ~8 % too large. It needs valid depth on the cloth.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.camera import PinholeCamera, RGBDFrame
from kinematics.errors import ConfigError, PerceptionError
from perception.mask import FabricMasker, check_mask


@dataclass(frozen=True)
class CoverageEstimate:
    coverage: float
    mask_px: int
    flat_px: float


def pixel_footprint_m2(camera: PinholeCamera, at_xy_m=(0.0, 0.0), table_z_m: float = 0.0) -> float:
    """Table-plane area (m^2) seen by the one pixel that images the world point (x, y, table_z)."""
    point = np.array([[at_xy_m[0], at_xy_m[1], table_z_m]], dtype=float)
    if camera.depth_of(point)[0] <= 0:
        raise ConfigError(f"world point {point[0].tolist()} is behind the camera")
    u, v = camera.project(point)[0]
    corners = np.array([[u - 0.5, v - 0.5], [u + 0.5, v - 0.5], [u + 0.5, v + 0.5], [u - 0.5, v + 0.5]])
    xy = camera.pixel_ray_to_plane(corners, table_z_m)[:, :2]
    x, y = xy[:, 0], xy[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


class CoverageEstimator:
    """``coverage(mask)`` = mask pixels / ``flat_px`` (Eq. 1)."""

    def __init__(self, flat_px: float, reference: str = "given"):
        if not np.isfinite(flat_px) or flat_px <= 0:
            raise ConfigError(f"flat-cloth pixel count must be positive, got {flat_px}")
        self.flat_px = float(flat_px)
        self.reference = reference

    @classmethod
    def from_flat_mask(cls, flat_mask) -> "CoverageEstimator":
        m = check_mask(flat_mask, min_pixels=1)
        return cls(float(m.sum()), reference="flat_capture")

    @classmethod
    def from_flat_capture(cls, frame: RGBDFrame, masker: FabricMasker) -> "CoverageEstimator":
        return cls.from_flat_mask(masker.mask(frame))

    @classmethod
    def from_flat_area(cls, flat_area_m2: float, camera: PinholeCamera, at_xy_m=(0.0, 0.0),
                       table_z_m: float = 0.0) -> "CoverageEstimator":
        if not np.isfinite(flat_area_m2) or flat_area_m2 <= 0:
            raise ConfigError(f"flat cloth area must be positive, got {flat_area_m2} m^2")
        return cls(flat_area_m2 / pixel_footprint_m2(camera, at_xy_m, table_z_m), reference="flat_area")

    def estimate(self, mask) -> CoverageEstimate:
        m = np.asarray(mask)
        if m.ndim != 2:
            raise PerceptionError(f"fabric mask must be 2-D (H, W), got shape {m.shape}")
        n = int(np.count_nonzero(m))
        return CoverageEstimate(coverage=n / self.flat_px, mask_px=n, flat_px=self.flat_px)

    def coverage(self, mask) -> float:
        return self.estimate(mask).coverage


class FootprintCoverageEstimator:
    """Coverage as covered table area / flat area: each mask pixel counts the horizontal area it
    sees at its own depth, so raised cloth is not over-counted (the mesh ground truth's measure)."""

    def __init__(self, flat_area_m2: float):
        if not np.isfinite(flat_area_m2) or flat_area_m2 <= 0:
            raise ConfigError(f"flat cloth area must be positive, got {flat_area_m2} m^2")
        self.flat_area_m2 = float(flat_area_m2)
        self._key = None
        self._k = None

    def _factor(self, camera: PinholeCamera) -> np.ndarray:
        key = (camera.width_px, camera.height_px, camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px,
               np.asarray(camera.world_from_camera, dtype=float).tobytes())
        if key != self._key:
            u, v = np.meshgrid(np.arange(camera.width_px) + 0.0, np.arange(camera.height_px) + 0.0)
            rc = np.stack([(u - camera.cx_px) / camera.fx_px, (v - camera.cy_px) / camera.fy_px, np.ones_like(u)], -1)
            norm = np.linalg.norm(rc, axis=-1)
            cos_alpha = 1.0 / norm
            cos_beta = np.abs((rc @ np.asarray(camera.world_from_camera, dtype=float)[:3, :3].T)[..., 2]) / norm
            if np.any(cos_beta < 1e-3):
                raise ConfigError("camera rays run parallel to the table: footprint coverage is undefined")
            self._k = cos_alpha / (cos_beta * camera.fx_px * camera.fy_px)
            self._key = key
        return self._k

    def area_m2(self, frame: RGBDFrame, mask) -> float:
        m = check_mask(mask, shape=frame.depth_m.shape, min_pixels=0)
        d = np.asarray(frame.depth_m, dtype=float)[m]
        if not np.all(np.isfinite(d)) or np.any(d <= 0):
            raise PerceptionError("footprint coverage needs valid depth on every cloth pixel")
        return float((self._factor(frame.camera)[m] * d * d).sum())

    def coverage(self, frame: RGBDFrame, mask) -> float:
        return self.area_m2(frame, mask) / self.flat_area_m2
