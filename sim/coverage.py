"""Cloth coverage: ground truth from the mesh, and a camera-mask measurement to check it against.

Coverage (paper Eq. 1) is the table area the cloth covers seen from above, over its flat area.
Ground truth projects every mesh triangle straight down and rasterises their *union* on a fine
grid (counting cell centres inside any triangle), so folded layers count once; a single
even-odd polygon fill would cancel overlapping layers instead.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.camera import RGBDFrame
from kinematics.errors import ConfigError, PerceptionError

# Triangles wider than this many cells (stretched or exploded) go through a per-triangle path so
# the vectorised window stays small.
_MAX_WINDOW_CELLS = 24


@dataclass(frozen=True)
class CoverageConfig:
    cell_m: float = 0.0025

    def __post_init__(self):
        if not np.isfinite(self.cell_m) or self.cell_m <= 0:
            raise ConfigError(f"coverage cell_m must be positive, got {self.cell_m}")


def _edge(ax, ay, bx, by, px, py):
    return (bx - ax) * (py - ay) - (by - ay) * (px - ax)


def _inside(tri_xy: np.ndarray, px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """Cell centres (…, k) inside triangles (…, 3, 2), either winding; boundary counts as inside."""
    a, b, c = (tri_xy[..., i, :] for i in range(3))
    e0 = _edge(a[..., :1], a[..., 1:], b[..., :1], b[..., 1:], px, py)
    e1 = _edge(b[..., :1], b[..., 1:], c[..., :1], c[..., 1:], px, py)
    e2 = _edge(c[..., :1], c[..., 1:], a[..., :1], a[..., 1:], px, py)
    return ((e0 >= 0) & (e1 >= 0) & (e2 >= 0)) | ((e0 <= 0) & (e1 <= 0) & (e2 <= 0))


def covered_area_m2(nodes_m: np.ndarray, triangles: np.ndarray, config: CoverageConfig = CoverageConfig()) -> float:
    """Area (m^2) of the union of the triangles projected onto the table plane."""
    v = np.asarray(nodes_m, dtype=float)
    t = np.asarray(triangles)
    if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
        raise ConfigError(f"nodes must be a finite (N, 3) array, got shape {v.shape}")
    if t.ndim != 2 or t.shape[1] != 3 or t.size == 0 or t.min() < 0 or t.max() >= len(v):
        raise ConfigError("triangles must be a non-empty (M, 3) array of valid node indices")
    h = config.cell_m
    xy = v[:, :2]
    origin = xy.min(axis=0) - h
    shape = np.ceil((xy.max(axis=0) - origin) / h).astype(int) + 2
    grid = np.zeros((shape[1], shape[0]), dtype=bool)
    tri = (xy[t] - origin) / h                                   # (M, 3, 2) in cell units
    lo = np.floor(tri.min(axis=1)).astype(int)
    hi = np.ceil(tri.max(axis=1)).astype(int)
    span = (hi - lo).max(axis=1)
    small = span <= _MAX_WINDOW_CELLS
    if np.any(small):
        ts, ls = tri[small], lo[small]
        w = int(span[small].max()) + 1
        ox, oy = np.meshgrid(np.arange(w), np.arange(w))
        cx = ls[:, :1] + ox.ravel()[None, :]                      # (m, w*w) cell indices
        cy = ls[:, 1:] + oy.ravel()[None, :]
        ins = _inside(ts, cx + 0.5, cy + 0.5)
        grid[cy[ins], cx[ins]] = True
    for k in np.flatnonzero(~small):
        xs, ys = np.meshgrid(np.arange(lo[k, 0], hi[k, 0] + 1), np.arange(lo[k, 1], hi[k, 1] + 1))
        ins = _inside(tri[k][None], xs.ravel()[None] + 0.5, ys.ravel()[None] + 0.5)[0]
        grid[ys.ravel()[ins], xs.ravel()[ins]] = True
    return float(grid.sum()) * h * h


def mesh_coverage(nodes_m, triangles, flat_area_m2: float, config: CoverageConfig = CoverageConfig()) -> float:
    """Ground-truth coverage: projected union area over the flat garment's area."""
    if not np.isfinite(flat_area_m2) or flat_area_m2 <= 0:
        raise ConfigError(f"flat_area_m2 must be positive, got {flat_area_m2}")
    return covered_area_m2(nodes_m, triangles, config) / flat_area_m2


def camera_coverage(frame: RGBDFrame, flat_area_m2: float, min_height_m: float = 0.0015,
                    table_z_m: float = 0.0, region_half_extent_m: float | None = None,
                    exclude_discs_m=()) -> float:
    """Coverage measured from an overhead RGB-D frame: pixels whose surface is above the table.

    Each pixel's footprint on a surface parallel to the image plane is z^2 / (fx fy), so raised
    cloth (nearer the camera, looking bigger) is not over-counted. Needs a camera looking straight
    down. ``region_half_extent_m`` limits the count to |x|, |y| below it; ``exclude_discs_m``
    ((x, y, radius) in world metres) leaves out e.g. the arm bases.
    """
    cam = frame.camera
    axis = cam.world_from_camera[:3, 2]
    if axis[2] > -0.999:
        raise PerceptionError("camera_coverage needs a camera looking straight down")
    if not np.isfinite(flat_area_m2) or flat_area_m2 <= 0:
        raise ConfigError(f"flat_area_m2 must be positive, got {flat_area_m2}")
    h, w = frame.depth_m.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))  # pixel index = pixel centre (sim.camera)
    z = frame.depth_m
    pts = cam.deproject(np.stack([u.ravel(), v.ravel()], axis=1), z.ravel()).reshape(h, w, 3)
    mask = pts[..., 2] > table_z_m + min_height_m
    if region_half_extent_m is not None:
        mask &= (np.abs(pts[..., 0]) < region_half_extent_m) & (np.abs(pts[..., 1]) < region_half_extent_m)
    for x, y, r in exclude_discs_m:
        mask &= (pts[..., 0] - x) ** 2 + (pts[..., 1] - y) ** 2 > r * r
    area = float(np.sum(z[mask] ** 2)) / (cam.fx_px * cam.fy_px)
    return area / flat_area_m2
