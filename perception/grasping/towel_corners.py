"""Towel corners checked against the fabric mask: a detected corner lying well inside the cloth is
not a corner the cloth has there (the detector marks the fold of a corner turned under), so it
is treated as undetected. Used by the geometric grasp policy and the unfold gate."""
from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from kinematics.errors import PerceptionError
from perception.keypoints.base import KEYPOINT_NAMES, Keypoint, KeypointSet
from perception.keypoints.ordering import order_towel_corners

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


def _outline_and_box(mask: np.ndarray, min_rectangularity: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The cloth pixel nearest each corner of the mask's minimum-area rectangle, and those box
    corners (both (4, 2), box order), or None below ``min_rectangularity``."""
    m = np.asarray(mask)
    if m.ndim != 2 or m.dtype != bool:
        raise PerceptionError(f"mask must be a 2-D bool image, got {m.dtype} {m.shape}")
    contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    outline = max(contours, key=cv2.contourArea)
    (_, (w, h), _) = rect = cv2.minAreaRect(outline)
    if w * h <= 0 or m.sum() / (w * h) < min_rectangularity:
        return None
    pts = outline.reshape(-1, 2).astype(float)
    box = cv2.boxPoints(rect).astype(float)
    nearest = np.stack([pts[int(np.argmin(np.linalg.norm(pts - c, axis=1)))] for c in box])
    return nearest, box


def outline_corners(mask: np.ndarray, min_rectangularity: float) -> KeypointSet | None:
    """The four corners of a towel lying nearly flat, read from its outline alone: the cloth pixel
    nearest each corner of the mask's minimum-area rectangle, named by the paper's corner rule
    (``perception.keypoints.ordering``). None when the mask fills less than
    ``min_rectangularity`` of that rectangle (a pile, not a sheet: its "corners" would be points
    on a crumpled edge). The detector can miss corners of an open towel (confidence 0.36-0.48 on
    two corners of one at coverage 0.83), and the outline still shows them."""
    found = _outline_and_box(mask, min_rectangularity)
    if found is None:
        return None
    return KeypointSet("towel", tuple(Keypoint(n, (float(u), float(v)), 1.0, True)
                                      for n, (u, v) in zip(TOWEL_CORNERS, order_towel_corners(found[0]))))


def complete_from_outline(keypoints: KeypointSet, mask: np.ndarray, min_rectangularity: float,
                          agree_px: float, min_detected: int = 2) -> tuple[KeypointSet, tuple[str, ...]]:
    """``keypoints`` with its undetected towel corners (two or more) taken from the outline's
    (``outline_corners``), and the names it filled in; otherwise unchanged, ``()``. Only when at
    least ``min_detected`` corners are detected, each within ``agree_px`` of the outline corner of
    its name (the outline is this towel's rectangle and the naming the detector's), and the cloth
    reaches each filled corner's box corner to within ``agree_px`` (a corner turned under cuts the
    rectangle's corner off). One missing corner is left to the parallelogram
    (``trees.gate.cloth_reaches_missing_corner``). The detector can miss two corners of a towel
    lying open a quarter turn from its flat pose, and the gate would wait for them."""
    if keypoints.fabric != "towel":
        return keypoints, ()
    detected = [k for k in keypoints.keypoints if k.visible and k.name in TOWEL_CORNERS]
    missing = [n for n in TOWEL_CORNERS if n not in keypoints.detected]
    if len(missing) < 2 or len(detected) < min_detected:
        return keypoints, ()
    found = _outline_and_box(mask, min_rectangularity)
    if found is None:
        return keypoints, ()
    nearest, box = found
    named = dict(zip(TOWEL_CORNERS, order_towel_corners(nearest)))
    if any(float(np.linalg.norm(np.asarray(k.uv_px) - named[k.name])) > agree_px for k in detected):
        return keypoints, ()
    for n in missing:
        i = int(np.argmin(np.linalg.norm(nearest - named[n], axis=1)))
        if float(np.linalg.norm(nearest[i] - box[i])) > agree_px:
            return keypoints, ()
    conf = 0.5 * min(k.confidence for k in detected)
    filled = {n: Keypoint(n, (float(named[n][0]), float(named[n][1])), conf, True) for n in missing}
    out = [filled.pop(k.name, k) for k in keypoints.keypoints]  # the detector's order kept
    return replace(keypoints, keypoints=tuple(out) + tuple(filled.values())), tuple(missing)
