"""Synthetic overhead frames of garment outlines lying on the table, for tests and benchmarks.

Pure geometry through the pinhole model (filled polygons at a given height above z = 0), no
physics and no cloth simulation: these frames have exact, known answers (mask, keypoints), which is
what unit tests of the geometric code need. They are never presented as simulator results.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from kinematics.camera import PinholeCamera, RGBDFrame
from kinematics.errors import ConfigError


def overhead_camera(height_m: float = 1.2, f_px: float = 600.0, width_px: int = 640, height_px: int = 480,
                    center_xy_m=(0.0, 0.0)) -> PinholeCamera:
    """A camera ``height_m`` above the table looking straight down, image +u along world +x and
    image +v along world -y (so world +y is the image's top)."""
    if height_m <= 0 or f_px <= 0:
        raise ConfigError(f"camera height and focal length must be positive, got {height_m}, {f_px}")
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # columns: cam x, y, z in world
    T[:3, 3] = [center_xy_m[0], center_xy_m[1], height_m]
    return PinholeCamera(width_px, height_px, f_px, f_px, width_px / 2.0, height_px / 2.0, T)


@dataclass(frozen=True)
class GarmentOutline:
    """A flat garment's outline (N, 2) and keypoints in metres, in the garment's own frame:
    +x = image right and +y = image top when placed unrotated under ``overhead_camera``."""

    fabric: str
    polygon_m: np.ndarray
    keypoints_m: dict = field(default_factory=dict)

    def placed(self, angle_rad: float = 0.0, offset_xy_m=(0.0, 0.0)) -> "GarmentOutline":
        """The outline rotated by ``angle_rad`` about +z (counter-clockwise seen from above) and moved."""
        c, s = np.cos(angle_rad), np.sin(angle_rad)
        R = np.array([[c, -s], [s, c]])
        off = np.asarray(offset_xy_m, dtype=float)
        return GarmentOutline(self.fabric, self.polygon_m @ R.T + off,
                              {k: np.asarray(v) @ R.T + off for k, v in self.keypoints_m.items()})

    @property
    def area_m2(self) -> float:
        x, y = self.polygon_m[:, 0], self.polygon_m[:, 1]
        return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def towel_outline(width_m: float = 0.5, height_m: float = 0.4) -> GarmentOutline:
    """A rectangle; keypoints are named by corner identity (``c_tl`` ... in the garment frame).
    The paper's corner1..4 labels depend on the image and come from ``order_towel_corners``."""
    w, h = width_m / 2, height_m / 2
    corners = np.array([[-w, h], [w, h], [w, -h], [-w, -h]])
    return GarmentOutline("towel", corners.copy(), {f"c{i}": corners[i] for i in range(4)})


def tshirt_outline(body_w_m: float = 0.38, body_h_m: float = 0.48, sleeve_len_m: float = 0.38,
                   sleeve_angle_rad: float = np.deg2rad(45), cuff_w_m: float = 0.10, armhole_m: float = 0.14,
                   neck_w_m: float = 0.14, neck_depth_m: float = 0.05) -> GarmentOutline:
    """A face-up short/long-sleeved T-shirt outline (child size by default, to fit the dual-Gen3
    workspace). Wearer's left is image right (+x) with the neck at the top (+y)."""
    bw, top, bot = body_w_m / 2, body_h_m / 2, -body_h_m / 2
    d = np.array([np.cos(-sleeve_angle_rad), np.sin(-sleeve_angle_rad)])  # down-and-out along the sleeve
    n = np.array([-np.sin(sleeve_angle_rad), -np.cos(sleeve_angle_rad)])  # across the sleeve, toward the hem
    shoulder = np.array([bw, top])
    cuff_top = shoulder + sleeve_len_m * d
    cuff_bot = cuff_top + cuff_w_m * n
    armpit = np.array([bw, top - armhole_m])
    waist = np.array([bw, bot])
    half = [np.array([0.0, top - neck_depth_m]), np.array([neck_w_m / 2, top]), shoulder, cuff_top, cuff_bot,
            armpit, waist]
    mirror = [p * np.array([-1.0, 1.0]) for p in half]
    polygon = np.array(half + [np.array([0.0, bot])] + mirror[::-1][:-1])
    flip = np.array([-1.0, 1.0])
    cuff_mid = (cuff_top + cuff_bot) / 2
    kps = {"left_shoulder": shoulder, "right_shoulder": shoulder * flip, "left_sleeve": cuff_mid,
           "right_sleeve": cuff_mid * flip, "left_waist": waist, "right_waist": waist * flip}
    return GarmentOutline("tshirt", polygon, kps)


def render_flat_frame(camera: PinholeCamera, outlines, height_m: float = 0.004,
                      cloth_rgb=(200, 60, 60), table_rgb=(90, 90, 90), depth_noise_m: float = 0.0,
                      rng: np.random.Generator | None = None) -> RGBDFrame:
    """Render outlines as flat sheets ``height_m`` above the table; later outlines lie on top,
    each one ``height_m`` higher than the previous."""
    H, W = camera.height_px, camera.width_px
    u, v = np.meshgrid(np.arange(W) + 0.0, np.arange(H) + 0.0)
    rays_c = np.stack([(u - camera.cx_px) / camera.fx_px, (v - camera.cy_px) / camera.fy_px, np.ones_like(u)], -1)
    R, o = camera.world_from_camera[:3, :3], camera.world_from_camera[:3, 3]
    ray_z = (rays_c @ R.T)[..., 2]
    # camera-z depth d of the point where the ray meets the plane z = h: o_z + d * ray_z = h
    depth = (0.0 - o[2]) / ray_z
    rgb = np.empty((H, W, 3), np.uint8)
    rgb[:] = np.asarray(table_rgb, np.uint8)
    for i, outline in enumerate(outlines):
        # 4x supersampled fill, then "pixel centre region at least half covered": plain fillPoly
        # also counts every pixel the edge touches and over-reports area by ~1 % for a garment.
        ss = 4
        layer = np.zeros((H * ss, W * ss), np.uint8)
        z = np.full(len(outline.polygon_m), (i + 1) * height_m)
        pts = (camera.project(np.column_stack([outline.polygon_m, z])) + 0.5) * ss - 0.5
        cv2.fillPoly(layer, [np.round(pts * 16).astype(np.int32)], 255, lineType=cv2.LINE_8, shift=4)
        hit = cv2.resize(layer, (W, H), interpolation=cv2.INTER_AREA) >= 128
        depth[hit] = ((i + 1) * height_m - o[2]) / ray_z[hit]
        rgb[hit] = np.asarray(cloth_rgb, np.uint8)
    if depth_noise_m > 0:
        rng = rng or np.random.default_rng(0)
        depth = depth + rng.normal(0.0, depth_noise_m, depth.shape)
    return RGBDFrame(rgb=rgb, depth_m=depth.astype(np.float32), camera=camera)


def keypoints_px(camera: PinholeCamera, outline: GarmentOutline) -> dict[str, np.ndarray]:
    """Project the outline's keypoints into the image (table plane)."""
    return {k: camera.project([[p[0], p[1], 0.0]])[0] for k, p in outline.keypoints_m.items()}
