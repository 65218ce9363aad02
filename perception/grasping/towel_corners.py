"""Towel corners checked against the fabric mask: a detected corner lying well inside the cloth is
not a corner the cloth has there (the detector marks the fold of a corner turned under), so it
is treated as undetected. Used by the geometric grasp policy and the unfold gate."""
from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from kinematics.errors import PerceptionError
from perception.keypoints.base import KEYPOINT_NAMES, KeypointSet

TOWEL_CORNERS = KEYPOINT_NAMES["towel"]


def drop_interior_corners(keypoints: KeypointSet, mask: np.ndarray, max_inside_px: float) -> KeypointSet:
    """``keypoints`` with every towel corner deeper than ``max_inside_px`` inside the cloth marked
    not visible; other fabrics are returned unchanged."""
    if keypoints.fabric != "towel":
        return keypoints
    m = np.asarray(mask)
    if m.ndim != 2 or m.dtype != bool:
        raise PerceptionError(f"mask must be a 2-D bool image, got {m.dtype} {m.shape}")
    dist = cv2.distanceTransform(np.pad(m, 1).astype(np.uint8), cv2.DIST_L2, 5)

    def inside(k) -> float:
        u, v = int(round(k.uv_px[0])), int(round(k.uv_px[1]))
        return float(dist[v + 1, u + 1]) if 0 <= v < m.shape[0] and 0 <= u < m.shape[1] else 0.0

    out = tuple(replace(k, visible=False) if k.visible and k.name in TOWEL_CORNERS and inside(k) > max_inside_px
                else k for k in keypoints.keypoints)
    return replace(keypoints, keypoints=out)
