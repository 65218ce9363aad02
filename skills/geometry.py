"""Image-space skill parameters -> world grasp points, and which arm takes which point.

Pure functions over numpy arrays and ``PinholeCamera``; no robot, no planning.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.camera import RGBDFrame
from kinematics.errors import ConfigError, PerceptionError
from skills.backend import ARMS
from skills.params import LineGraspParams


@dataclass(frozen=True)
class GraspGeometryConfig:
    """How pixels become tool targets."""

    depth_window_px: int = 2  # median over a (2k+1)^2 window: depth at cloth edges is speckled
    # Pinch point this far below the seen surface; negative = above it. Aiming just above the top
    # layer pinches that layer alone: 4 mm below it, a crumpled pile is caught several layers deep
    # and the lifted towel hangs as a bundle (fling, seed 0: coverage 0.12 -> 0.12 at +4 mm,
    # -> 0.39 at -8 mm; -4 mm and -8 mm measured alike on seeds 0-2).
    grasp_depth_m: float = -0.004
    min_tool_height_m: float = 0.004  # never drive the pinch point into the table
    extreme_inset_px: float = 3.0  # mask extremes sit on the edge: step inward so the pads catch cloth
    line_step_px: float = 0.5

    def __post_init__(self):
        if self.depth_window_px < 0 or self.line_step_px <= 0 or self.extreme_inset_px < 0:
            raise ConfigError(f"invalid GraspGeometryConfig {self}")


def _check_pixel(frame: RGBDFrame, pixel_px) -> np.ndarray:
    p = np.asarray(pixel_px, dtype=float).reshape(-1)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise PerceptionError(f"a pixel must be two finite numbers (u, v), got {pixel_px!r}")
    w, h = frame.camera.width_px, frame.camera.height_px
    if not (0 <= p[0] <= w - 1 and 0 <= p[1] <= h - 1):
        raise PerceptionError(f"pixel {tuple(p)} lies outside the {w} x {h} image")
    return p


def depth_at_px(frame: RGBDFrame, pixel_px, window_px: int = 2) -> float:
    """Median of the valid (finite, positive) depths in a small window around ``pixel_px``."""
    u, v = _check_pixel(frame, pixel_px)
    r, c = int(round(v)), int(round(u))
    d = frame.depth_m[max(r - window_px, 0): r + window_px + 1, max(c - window_px, 0): c + window_px + 1]
    valid = d[np.isfinite(d) & (d > 0)]
    if valid.size == 0:
        raise PerceptionError(f"no valid depth within {window_px} px of pixel ({u:.1f}, {v:.1f})")
    return float(np.median(valid))


def grasp_point_m(frame: RGBDFrame, pixel_px, cfg: GraspGeometryConfig = GraspGeometryConfig()) -> np.ndarray:
    """World tool target (3,) for grasping the cloth seen at ``pixel_px``.

    The pixel is deprojected with its depth; the height is lowered by ``grasp_depth_m`` (raised
    when negative) and kept above ``min_tool_height_m``.
    """
    p = _check_pixel(frame, pixel_px)
    d = depth_at_px(frame, p, cfg.depth_window_px)
    point = frame.camera.deproject(p[None], np.array([d]))[0]
    point[2] = max(point[2] - cfg.grasp_depth_m, cfg.min_tool_height_m)
    return point


def place_point_m(frame: RGBDFrame, pixel_px, height_m: float) -> np.ndarray:
    """World point above the table under ``pixel_px`` at ``height_m`` (the place target).

    Places aim at the table plane rather than at the seen depth: a place pixel may be on cloth,
    on the table, or (for folds) on cloth that will have moved by the time the arm gets there.
    """
    p = _check_pixel(frame, pixel_px)
    point = frame.camera.pixel_ray_to_plane(p[None], 0.0)[0]
    point[2] = height_m
    return point


def _check_mask(mask, frame: RGBDFrame | None = None) -> np.ndarray:
    m = np.asarray(mask)
    if m.ndim != 2:
        raise PerceptionError(f"mask must be a 2-D boolean image, got shape {m.shape}")
    if frame is not None and m.shape != (frame.camera.height_px, frame.camera.width_px):
        raise PerceptionError(f"mask shape {m.shape} does not match the frame "
                              f"({frame.camera.height_px}, {frame.camera.width_px})")
    if not m.any():
        raise PerceptionError("mask is empty: no cloth pixel")
    return m.astype(bool)


def mask_extremes_on_line(mask, center_px, angle_rad: float,
                          cfg: GraspGeometryConfig = GraspGeometryConfig()) -> tuple[np.ndarray, np.ndarray]:
    """The two farthest-apart mask pixels on the line through ``center_px`` at ``angle_rad``
    (DextAIRity's grasp rule), each moved ``extreme_inset_px`` toward the other.

    Returned in order of increasing line parameter (the first lies toward -direction).
    """
    m = _check_mask(mask)
    c = np.asarray(center_px, dtype=float).reshape(2)
    if not np.all(np.isfinite(c)) or not np.isfinite(angle_rad):
        raise PerceptionError(f"line through {center_px!r} at {angle_rad!r} rad is not finite")
    h, w = m.shape
    direction = np.array([np.cos(angle_rad), np.sin(angle_rad)])
    reach = float(np.hypot(h, w))
    t = np.arange(-reach, reach + cfg.line_step_px, cfg.line_step_px)
    pts = c + t[:, None] * direction
    cols, rows = np.rint(pts[:, 0]).astype(int), np.rint(pts[:, 1]).astype(int)
    inside = (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
    hit = np.zeros_like(inside)
    hit[inside] = m[rows[inside], cols[inside]]
    if not hit.any():
        raise PerceptionError(f"the line through {tuple(c)} at {angle_rad:.3f} rad crosses no cloth pixel")
    t_hit = t[hit]
    t0, t1 = float(t_hit.min()), float(t_hit.max())
    inset = min(cfg.extreme_inset_px, (t1 - t0) / 2)
    if t1 - t0 - 2 * inset < 1.0:
        raise PerceptionError(f"the cloth is under 1 px wide along the line through {tuple(c)}")
    return c + (t0 + inset) * direction, c + (t1 - inset) * direction


def line_grasp_pixels(params: LineGraspParams, mask=None,
                      cfg: GraspGeometryConfig = GraspGeometryConfig()) -> tuple[np.ndarray, np.ndarray]:
    """The two grasp pixels of (C, theta, omega): omega apart on the line, or the mask's extremes."""
    c = np.asarray(params.center_px, dtype=float).reshape(2)
    if not np.all(np.isfinite(c)) or not np.isfinite(params.angle_rad):
        raise PerceptionError(f"line grasp parameters must be finite, got {params}")
    if params.width_px is None:
        if mask is None:
            raise PerceptionError("width_px is None (grasp at the mask extremes) but no mask was given")
        return mask_extremes_on_line(mask, c, params.angle_rad, cfg)
    if not np.isfinite(params.width_px) or params.width_px <= 0:
        raise PerceptionError(f"width_px must be positive, got {params.width_px}")
    half = 0.5 * params.width_px * np.array([np.cos(params.angle_rad), np.sin(params.angle_rad)])
    return c - half, c + half


def mask_centroid_px(mask) -> np.ndarray:
    """Centre (u, v) of the cloth mask's pixels."""
    rows, cols = np.nonzero(_check_mask(mask))
    return np.array([cols.mean(), rows.mean()])


def assign_arms(points_m, base_positions_m: dict[str, np.ndarray]) -> dict[str, int]:
    """Which of two world points each arm takes: the assignment with the smaller summed
    horizontal distance to the bases (so the left arm takes the point nearer its own base
    unless that forces the right arm across)."""
    p = np.asarray(points_m, dtype=float)
    if p.shape != (2, 3):
        raise PerceptionError(f"assign_arms needs two 3-D points, got shape {p.shape}")
    left, right = (np.asarray(base_positions_m[a], dtype=float)[:2] for a in ARMS)

    def dist(a, b):
        return float(np.linalg.norm(a - b))
    straight = dist(left, p[0, :2]) + dist(right, p[1, :2])
    crossed = dist(left, p[1, :2]) + dist(right, p[0, :2])
    return {"left": 0, "right": 1} if straight <= crossed else {"left": 1, "right": 0}


def resolve_line_grasp(frame: RGBDFrame, params: LineGraspParams, mask, base_positions_m: dict[str, np.ndarray],
                       cfg: GraspGeometryConfig = GraspGeometryConfig()) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """arm -> (grasp pixel, world grasp point) for a (C, theta, omega) line grasp."""
    if mask is not None:
        _check_mask(mask, frame)
    pixels = line_grasp_pixels(params, mask, cfg)
    points = np.stack([grasp_point_m(frame, px, cfg) for px in pixels])
    which = assign_arms(points, base_positions_m)
    return {arm: (pixels[i], points[i]) for arm, i in which.items()}
