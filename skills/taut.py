"""Is the cloth stretched between the grippers? Judged from the front camera's depth image.

The front camera looks at the hanging cloth from the side the arms face. The two tool points are
projected into its image; between them, each column is scanned downward from the line joining
the tools for the first pixel whose depth lies within ``depth_band_m`` of the tools' depth (the
cloth hangs in the tools' plane; table, floor and background are farther). The largest drop of
that top edge below the tools' line, in the middle of the span, is the sag.

The same image also says how far the cloth hangs below the tools (``measure_hang``): the lowest
cloth pixel, deprojected with its depth, is the hanging cloth's bottom; the fling lays the cloth
down from that height (``skills.fling``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.camera import RGBDFrame
from kinematics.errors import ConfigError, PerceptionError


@dataclass(frozen=True)
class SagConfig:
    depth_band_m: float = 0.20
    middle_fraction: float = 0.6  # columns near the fingers show the gripper itself: skip them
    above_line_px: int = 2  # start the scan a little above the tools' line (the edge can bulge up)

    def __post_init__(self):
        if not (0 < self.middle_fraction <= 1) or self.depth_band_m <= 0 or self.above_line_px < 0:
            raise ConfigError(f"invalid SagConfig {self}")


@dataclass(frozen=True)
class SagMeasurement:
    sag_m: float  # top-edge drop below the tools' line, metres at the tools' depth; inf if no cloth seen
    columns_with_cloth: int
    columns_scanned: int


def _project_tools(frame: RGBDFrame, tool_a_m, tool_b_m, what: str):
    """(camera, tools (2, 3) world m, tool depths (2,), tool pixels (2, 2)) of two finite 3-D tool
    points in front of the camera."""
    cam = frame.camera
    tools = np.array([tool_a_m, tool_b_m], dtype=float)
    if tools.shape != (2, 3) or not np.all(np.isfinite(tools)):
        raise PerceptionError(f"{what} needs two finite 3-D tool points, got {tool_a_m}, {tool_b_m}")
    depth_tools = cam.depth_of(tools)
    if np.any(depth_tools <= 0):
        raise PerceptionError("a tool point is behind the front camera: check the camera placement")
    return cam, tools, depth_tools, cam.project(tools)


def measure_sag(frame: RGBDFrame, tool_a_m, tool_b_m, cfg: SagConfig = SagConfig()) -> SagMeasurement:
    """Sag of the cloth's top edge between two tool points (world, m) seen in ``frame``."""
    cam, _, depth_tools, uv = _project_tools(frame, tool_a_m, tool_b_m, "measure_sag")
    if uv[0, 0] > uv[1, 0]:
        uv, depth_tools = uv[::-1], depth_tools[::-1]
    (u0, v0), (u1, v1) = uv
    span = u1 - u0
    margin = 0.5 * (1 - cfg.middle_fraction) * span
    cols = np.arange(int(np.ceil(u0 + margin)), int(np.floor(u1 - margin)) + 1)
    cols = cols[(cols >= 0) & (cols < cam.width_px)]
    if cols.size == 0:
        raise PerceptionError(f"the tools are not both in the front camera's view (pixels {uv.tolist()})")
    frac = (cols - u0) / span if span > 0 else np.zeros(len(cols))
    line_v = v0 + frac * (v1 - v0)
    line_depth = depth_tools[0] + frac * (depth_tools[1] - depth_tools[0])
    depth = frame.depth_m[:, cols]  # (H, n)
    near = np.isfinite(depth) & (np.abs(depth - line_depth[None, :]) < cfg.depth_band_m)
    rows = np.arange(cam.height_px)[:, None]
    near &= rows >= (line_v - cfg.above_line_px)[None, :]
    has = near.any(axis=0)
    if not has.any():
        return SagMeasurement(float("inf"), 0, int(cols.size))
    top = np.argmax(near, axis=0).astype(float)
    drop_px = np.where(has, top - line_v, np.inf)
    # Metres per pixel at the cloth's depth: a pinhole maps dv pixels to dv * z / fy metres.
    drop_m = drop_px * line_depth / cam.fy_px
    return SagMeasurement(float(np.max(drop_m)), int(has.sum()), int(cols.size))


@dataclass(frozen=True)
class HangConfig:
    depth_band_m: float = 0.25  # wider than the sag's: the free end swings out of the tools' plane
    side_margin_m: float = 0.10  # columns this far outside the tools (at their depth) are scanned too
    table_z_m: float = 0.0
    # Pixels this close above the table are table, not cloth (the table top lies in the depth band).
    above_table_m: float = 0.015
    # The bottom is this low percentile of the columns' lowest cloth pixels, not their minimum: a
    # few stray pixels at an edge of the depth band must not move it.
    bottom_percentile: float = 2.0

    def __post_init__(self):
        if self.depth_band_m <= 0 or self.side_margin_m < 0 or self.above_table_m < 0:
            raise ConfigError(f"invalid HangConfig {self}")
        if not 0 <= self.bottom_percentile < 50:
            raise ConfigError(f"HangConfig.bottom_percentile must be in [0, 50), got {self.bottom_percentile}")


@dataclass(frozen=True)
class HangMeasurement:
    bottom_z_m: float  # world height of the hanging cloth's bottom; nan if no cloth seen
    hang_m: float  # mean tool height minus bottom_z_m; nan if no cloth seen
    cloth_pixels: int


def measure_hang(frame: RGBDFrame, tool_a_m, tool_b_m, cfg: HangConfig = HangConfig()) -> HangMeasurement:
    """How far the cloth hangs below two tool points (world, m) seen in ``frame``."""
    cam, tools, depth_tools, uv = _project_tools(frame, tool_a_m, tool_b_m, "measure_hang")
    d_mean = float(depth_tools.mean())
    margin_px = cfg.side_margin_m * cam.fx_px / d_mean
    u_lo = max(int(np.floor(uv[:, 0].min() - margin_px)), 0)
    u_hi = min(int(np.ceil(uv[:, 0].max() + margin_px)), cam.width_px - 1)
    v_lo = max(int(np.floor(uv[:, 1].min())), 0)
    if u_lo > u_hi or v_lo >= cam.height_px:
        raise PerceptionError(f"the tools are not both in the front camera's view (pixels {uv.tolist()})")
    depth = frame.depth_m[v_lo:, u_lo:u_hi + 1]
    near = np.isfinite(depth) & (np.abs(depth - d_mean) < cfg.depth_band_m)
    vs, us = np.nonzero(near)
    if vs.size == 0:
        return HangMeasurement(float("nan"), float("nan"), 0)
    z = cam.deproject(np.c_[us + u_lo, vs + v_lo], depth[vs, us])[:, 2]
    keep = z > cfg.table_z_m + cfg.above_table_m
    if not keep.any():
        return HangMeasurement(float("nan"), float("nan"), 0)
    us, z = us[keep], z[keep]
    # Lowest cloth point of each column: the bottom edge's profile.
    lowest = np.full(depth.shape[1], np.inf)
    np.minimum.at(lowest, us, z)
    lowest = lowest[np.isfinite(lowest)]
    bottom = float(np.percentile(lowest, cfg.bottom_percentile))
    return HangMeasurement(bottom, float(tools[:, 2].mean() - bottom), int(z.size))
