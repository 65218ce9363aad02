"""Fabric mask from one overhead RGB-D frame (no simulator segmentation).

A pixel is cloth when the surface it sees stands above the table plane (depth deprojected through
the camera model) and/or when its colour differs from the table's. Depth alone finds every layer of
a crumpled cloth but can miss a cloth lying perfectly flat when the sensor's noise exceeds the
cloth's thickness; colour alone finds flat cloth but fails when the cloth has the table's colour.
``MaskConfig.method`` picks the rule so each setup can use what its sensor supports.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from kinematics.camera import PinholeCamera, RGBDFrame
from kinematics.errors import ConfigError, PerceptionError

_METHODS = ("depth", "colour", "depth_or_colour")


@dataclass(frozen=True)
class MaskConfig:
    method: str = "depth"
    table_z_m: float = 0.0
    # Above the table's depth noise yet below a flat cloth's rest height (pybullet's collision
    # margin keeps a flat cloth a few mm up; a real cloth is 1-3 mm thick).
    min_height_m: float = 0.0015
    # Anything higher is an arm or a held cloth, not cloth lying on the table.
    max_height_m: float = 0.35
    # World-frame (x_min, x_max, y_min, y_max) region where cloth may lie; None = whole image.
    # The default is the 0.8 m dual-Gen3 cloth workspace plus margin, stopping short of the arm
    # bases at x = +-0.6 m (their housings stand inside the height band and would count as cloth)
    # and of the parked grippers (retract pose: 0.21 m up at x = +-0.465 m; their finger tips'
    # table-plane points reach in to x = +-0.52 m, and their slivers would widen the keypoint crop
    # of a towel until the UNet misses its corners).
    workspace_xy_m: tuple[float, float, float, float] | None = (-0.50, 0.50, -0.6, 0.6)
    # Table colour (RGB 0..255); None = the median colour of the image border (cloth rarely
    # reaches all four borders of the overhead view).
    table_rgb: tuple[float, float, float] | None = None
    colour_threshold: float = 45.0  # Euclidean RGB distance to call a pixel "not table"
    open_kernel_px: int = 3  # removes speckle from depth noise / anti-aliased edges
    min_component_px: int = 30  # connected blobs smaller than this are noise
    min_pixels: int = 50  # fewer cloth pixels than this counts as "no cloth"
    # Fraction of pixels allowed to have no depth reading (NaN/0) before the frame is rejected.
    max_invalid_depth_fraction: float = 0.0

    def __post_init__(self):
        if self.method not in _METHODS:
            raise ConfigError(f"MaskConfig.method must be one of {_METHODS}, got {self.method!r}")
        if not 0.0 <= self.min_height_m < self.max_height_m:
            raise ConfigError(f"need 0 <= min_height_m < max_height_m, got {self.min_height_m}, {self.max_height_m}")
        if self.colour_threshold <= 0:
            raise ConfigError(f"colour_threshold must be positive, got {self.colour_threshold}")
        if not 0.0 <= self.max_invalid_depth_fraction < 1.0:
            raise ConfigError(f"max_invalid_depth_fraction must be in [0, 1), got {self.max_invalid_depth_fraction}")
        if self.open_kernel_px < 0 or self.min_component_px < 0 or self.min_pixels < 1:
            raise ConfigError("open_kernel_px and min_component_px must be >= 0, min_pixels >= 1")


class HeightMapper:
    """World-frame height above the table of what each pixel sees, from camera-z depth.

    A pixel's world point is ``o + d * R @ [(u-cx)/fx, (v-cy)/fy, 1]``, so its z is
    ``o_z + d * ray_z(u, v)``; the rays depend on the camera alone and are computed once per camera
    (float32: millimetre precision is ample and halves the memory traffic).
    """

    def __init__(self):
        self._key = None
        self._rays_w = None
        self._origin = None
        self._ws_key = None
        self._ws = None

    def _prepare(self, camera: PinholeCamera) -> None:
        key = (camera.width_px, camera.height_px, camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px,
               np.asarray(camera.world_from_camera, dtype=float).tobytes())
        if key == self._key:
            return
        u, v = np.meshgrid(np.arange(camera.width_px) + 0.0, np.arange(camera.height_px) + 0.0)
        rays_c = np.stack([(u - camera.cx_px) / camera.fx_px, (v - camera.cy_px) / camera.fy_px,
                           np.ones_like(u)], axis=-1)
        R = np.asarray(camera.world_from_camera, dtype=float)[:3, :3]
        self._rays_w = np.ascontiguousarray((rays_c @ R.T).transpose(2, 0, 1)).astype(np.float32)  # (3, H, W)
        self._origin = np.asarray(camera.world_from_camera, dtype=float)[:3, 3]
        self._key = key
        self._ws_key = None

    def height_m(self, frame: RGBDFrame, table_z_m: float = 0.0) -> np.ndarray:
        self._prepare(frame.camera)
        d = np.asarray(frame.depth_m, dtype=np.float32)
        return d * self._rays_w[2] + np.float32(self._origin[2] - table_z_m)

    def xy_m(self, frame: RGBDFrame) -> np.ndarray:
        """World (x, y) of every pixel's surface point, (H, W, 2)."""
        self._prepare(frame.camera)
        d = np.asarray(frame.depth_m, dtype=np.float32)
        return np.stack([self._origin[0] + d * self._rays_w[0], self._origin[1] + d * self._rays_w[1]], axis=-1)

    def table_workspace(self, camera: PinholeCamera, workspace_xy_m, table_z_m: float = 0.0) -> np.ndarray:
        """Pixels whose ray meets the table plane inside the workspace rectangle (per camera, cached).
        Cloth lies within millimetres to centimetres of the table, so its pixels are classified as
        their table-plane point is; tall objects near the edge (arm bases) land further out."""
        self._prepare(camera)
        key = (self._key, tuple(workspace_xy_m), table_z_m)
        if key != self._ws_key:
            t = (table_z_m - self._origin[2]) / self._rays_w[2]
            x = self._origin[0] + t * self._rays_w[0]
            y = self._origin[1] + t * self._rays_w[1]
            x0, x1, y0, y1 = workspace_xy_m
            self._ws = (t > 0) & (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
            self._ws_key = key
        return self._ws


class FabricMasker:
    """``mask(frame)`` -> bool (H, W) fabric mask. Holds only a per-camera geometry cache."""

    name = "depth_colour_masker"

    def __init__(self, config: MaskConfig | None = None):
        self.config = config or MaskConfig()
        self._heights = HeightMapper()

    def mask(self, frame: RGBDFrame, allow_empty: bool = False) -> np.ndarray:
        """The fabric mask. Raises PerceptionError on unusable depth, or when fewer than
        ``min_pixels`` cloth pixels remain and ``allow_empty`` is False."""
        if not isinstance(frame, RGBDFrame):
            raise PerceptionError(f"expected an RGBDFrame, got {type(frame).__name__}")
        cfg = self.config
        depth = np.asarray(frame.depth_m)
        valid = np.isfinite(depth) & (depth > 0)
        invalid_fraction = 1.0 - valid.mean()
        if invalid_fraction > cfg.max_invalid_depth_fraction:
            raise PerceptionError(
                f"depth image has {invalid_fraction:.1%} invalid pixels (NaN, inf or <= 0); "
                f"MaskConfig.max_invalid_depth_fraction allows {cfg.max_invalid_depth_fraction:.1%}")
        rgb = np.asarray(frame.rgb)
        if rgb.dtype != np.uint8:
            raise PerceptionError(f"rgb must be uint8, got {rgb.dtype}")

        height = self._heights.height_m(frame, cfg.table_z_m)
        # NaN heights compare False, so invalid pixels fall out of the depth test by themselves.
        not_too_high = height <= cfg.max_height_m
        if cfg.method in ("depth", "depth_or_colour"):
            by_depth = valid & (height >= cfg.min_height_m) & not_too_high
        if cfg.method in ("colour", "depth_or_colour"):
            by_colour = self._colour_mask(rgb) & (not_too_high | ~valid)
        if cfg.method == "depth":
            m = by_depth
        elif cfg.method == "colour":
            m = by_colour
        else:
            m = by_depth | by_colour

        if cfg.workspace_xy_m is not None:
            m &= self._heights.table_workspace(frame.camera, cfg.workspace_xy_m, cfg.table_z_m)

        m = self._clean(m)
        n = int(m.sum())
        if n < cfg.min_pixels and not allow_empty:
            raise PerceptionError(
                f"fabric mask is empty ({n} pixels < min_pixels={cfg.min_pixels}): no cloth on the table "
                f"in view, or MaskConfig (method={cfg.method!r}, min_height_m={cfg.min_height_m}) does not fit")
        return m

    def _colour_mask(self, rgb: np.ndarray) -> np.ndarray:
        cfg = self.config
        if cfg.table_rgb is not None:
            table = np.asarray(cfg.table_rgb, dtype=float)
        else:
            border = np.concatenate([rgb[0], rgb[-1], rgb[:, 0], rgb[:, -1]]).astype(float)
            table = np.median(border, axis=0)
        diff = rgb.astype(np.int16) - np.round(table).astype(np.int16)
        d2 = (diff.astype(np.int32) ** 2).sum(axis=-1)
        return d2 > cfg.colour_threshold ** 2

    def _clean(self, m: np.ndarray) -> np.ndarray:
        cfg = self.config
        m8 = m.astype(np.uint8)
        if cfg.open_kernel_px > 1:
            kernel = np.ones((cfg.open_kernel_px, cfg.open_kernel_px), np.uint8)
            m8 = cv2.morphologyEx(m8, cv2.MORPH_OPEN, kernel)
        if cfg.min_component_px > 0:
            # labelling only the bounding box of what is left costs a third of labelling the image
            x, y, w, h = cv2.boundingRect(m8)
            out = np.zeros(m8.shape, dtype=bool)
            if w == 0 or h == 0:
                return out
            n, labels, stats, _ = cv2.connectedComponentsWithStats(m8[y:y + h, x:x + w], connectivity=8)
            keep = np.zeros(n, dtype=bool)
            keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= cfg.min_component_px
            out[y:y + h, x:x + w] = keep[labels]
            return out
        return m8.astype(bool)


def check_mask(mask, shape: tuple[int, int] | None = None, min_pixels: int = 1) -> np.ndarray:
    """Validate a fabric mask argument: bool-able 2-D array, optional expected (H, W), non-empty."""
    m = np.asarray(mask)
    if m.ndim != 2:
        raise PerceptionError(f"fabric mask must be 2-D (H, W), got shape {m.shape}")
    if shape is not None and m.shape != tuple(shape):
        raise PerceptionError(f"fabric mask shape {m.shape} does not match the image {tuple(shape)}")
    if m.dtype != bool:
        if not np.issubdtype(m.dtype, np.integer):
            raise PerceptionError(f"fabric mask must be bool or integer 0/1, got dtype {m.dtype}")
        m = m != 0
    if int(m.sum()) < min_pixels:
        raise PerceptionError(f"fabric mask has {int(m.sum())} pixels, need at least {min_pixels}")
    return m
