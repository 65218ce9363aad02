"""The paper's towel-corner labelling, shared by labels, the heuristic detector and the net.

corner1 is the corner furthest toward the image's top-left (smallest u + v); corner2..4 follow
clockwise as seen on screen (with v pointing down, clockwise is increasing atan2(v, u)). Using
u + v instead of the distance to pixel (0, 0) makes the label depend on the towel alone, not on
where it lies in the image, so a detector that sees only a crop around the cloth can learn it.
"""
from __future__ import annotations

import numpy as np

from kinematics.errors import PerceptionError
from perception.keypoints.base import KeypointSet

TOWEL_CORNERS = ("corner1", "corner2", "corner3", "corner4")  # clockwise, so neighbours are +-1


def order_towel_corners(corners_uv) -> np.ndarray:
    """(4, 2) corners in any order -> (4, 2) as corner1..corner4. Returns the permutation too
    via ``order_towel_corner_indices``."""
    pts = np.asarray(corners_uv, dtype=float)
    return pts[order_towel_corner_indices(pts)]


def order_towel_corner_indices(corners_uv) -> np.ndarray:
    pts = np.asarray(corners_uv, dtype=float)
    if pts.shape != (4, 2) or not np.all(np.isfinite(pts)):
        raise PerceptionError(f"need 4 finite (u, v) corners, got shape {pts.shape}")
    c = pts.mean(axis=0)
    ang = np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0])
    cw = np.argsort(ang)
    first = int(np.argmin(pts[cw].sum(axis=1)))
    return np.roll(cw, -first)


def missing_towel_corner(keypoints: KeypointSet) -> tuple[str, np.ndarray] | None:
    """With exactly three towel corners detected: the missing one's name and where the
    parallelogram of the other three puts it (a towel, folded or not, stays a rectangle)."""
    if keypoints.fabric != "towel":
        return None
    found = {n: keypoints.uv(n) for n in TOWEL_CORNERS if keypoints.uv(n) is not None}
    if len(found) != 3:
        return None
    i = next(k for k, n in enumerate(TOWEL_CORNERS) if n not in found)
    nb1, nb2, opposite = (TOWEL_CORNERS[(i + d) % 4] for d in (1, 3, 2))
    return TOWEL_CORNERS[i], found[nb1] + found[nb2] - found[opposite]
