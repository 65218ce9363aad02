"""Is the cloth stretched between the grippers? Judged from the front camera's depth image.

The front camera looks at the hanging cloth from the side the arms face. The two tool points are
projected into its image; between them, each column is scanned downward from the line joining
the tools for the first pixel whose depth lies within ``depth_band_m`` of the tools' depth (the
cloth hangs in the tools' plane; table, floor and background are farther). The largest drop of
that top edge below the tools' line, in the middle of the span, is the sag.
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


def measure_sag(frame: RGBDFrame, tool_a_m, tool_b_m, cfg: SagConfig = SagConfig()) -> SagMeasurement:
    """Sag of the cloth's top edge between two tool points (world, m) seen in ``frame``."""
    cam = frame.camera
    tools = np.array([tool_a_m, tool_b_m], dtype=float)
    if tools.shape != (2, 3) or not np.all(np.isfinite(tools)):
        raise PerceptionError(f"measure_sag needs two finite 3-D tool points, got {tool_a_m}, {tool_b_m}")
    depth_tools = cam.depth_of(tools)
    if np.any(depth_tools <= 0):
        raise PerceptionError("a tool point is behind the front camera: check the camera placement")
    uv = cam.project(tools)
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
