"""A geometric keypoint detector from the fabric mask's outline (no learning).

Towel: the largest-area quadrilateral with vertices on the mask's convex hull; its corners are the
keypoints, reported visible only when the quadrilateral explains the mask (fill ratio) and the
corner's angle is near a right angle.

T-shirt: on a polygonal approximation of the outline, the two deepest convexity defects are the
armpits. Between them one outline arc is the hem (straight) and the other runs cuff - shoulder -
neck - shoulder - cuff. The hem arc's ends are the waist corners, the cuff is the polygon edge
farthest from the armpit (visible only if it is a sleeve's length away), the shoulder is the
corner of the top arc between cuff and neck. "left"
is the wearer's left = image right with the neck toward the image top (``keypoints/base.py``).
With fewer than two clear armpits (a sleeve folded onto the body) nothing is reported visible.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import cv2
import numpy as np

from kinematics.camera import RGBDFrame
from kinematics.errors import ConfigError, PerceptionError
from perception.keypoints.base import KEYPOINT_NAMES, Keypoint, KeypointSet
from perception.keypoints.ordering import order_towel_corner_indices
from perception.mask import check_mask


@dataclass(frozen=True)
class HeuristicKeypointConfig:
    approx_eps_frac: float = 0.012  # polygon approximation tolerance, fraction of sqrt(mask area)
    min_mask_px: int = 200
    # towel
    max_hull_vertices: int = 28  # hull simplified to at most this many before the quad search
    min_quad_fill: float = 0.85  # mask area / quadrilateral area
    max_corner_angle_error_rad: float = np.deg2rad(35)
    # T-shirt
    min_armpit_depth_frac: float = 0.12  # defect depth / sqrt(mask area)
    min_neck_depth_frac: float = 0.02
    min_shoulder_corner_frac: float = 0.04  # shoulder distance from the cuff-neck chord / sqrt(area)
    # armpit-to-cuff distance / sqrt(area): shorter means the "sleeve" is a fold or the body edge
    # (a flat child-size shirt measures ~0.6)
    min_sleeve_frac: float = 0.35
    min_visible_confidence: float = 0.5

    def __post_init__(self):
        if not 0 < self.approx_eps_frac < 0.2:
            raise ConfigError(f"approx_eps_frac must be in (0, 0.2), got {self.approx_eps_frac}")
        if self.max_hull_vertices < 4:
            raise ConfigError("max_hull_vertices must be >= 4")


def _largest_contour(mask: np.ndarray) -> np.ndarray:
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise PerceptionError("fabric mask has no outline")
    return max(contours, key=cv2.contourArea)


def _poly_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _interior_angles(quad: np.ndarray) -> np.ndarray:
    prev, nxt = np.roll(quad, 1, axis=0) - quad, np.roll(quad, -1, axis=0) - quad
    cos = (prev * nxt).sum(1) / (np.linalg.norm(prev, axis=1) * np.linalg.norm(nxt, axis=1) + 1e-9)
    return np.arccos(np.clip(cos, -1, 1))


def _cyc(a: int, b: int, n: int) -> list[int]:
    """Indices a, a+1, ..., b (inclusive) going forward around a cycle of length n."""
    return [(a + i) % n for i in range((b - a) % n + 1)]


def _point_line_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    n = np.linalg.norm(d)
    if n < 1e-9:
        return np.linalg.norm(p - a, axis=-1)
    return np.abs(d[0] * (p[..., 1] - a[1]) - d[1] * (p[..., 0] - a[0])) / n


class HeuristicKeypointDetector:
    """Geometric baseline implementing ``KeypointDetector``; needs only the mask."""

    name = "heuristic_outline_keypoints"

    def __init__(self, config: HeuristicKeypointConfig | None = None):
        self.config = config or HeuristicKeypointConfig()

    def detect(self, frame: RGBDFrame | None, mask: np.ndarray, fabric: str) -> KeypointSet:
        if fabric not in KEYPOINT_NAMES:
            raise PerceptionError(f"unknown fabric {fabric!r}; known: {tuple(KEYPOINT_NAMES)}")
        shape = None if frame is None else frame.depth_m.shape
        m = check_mask(mask, shape=shape, min_pixels=self.config.min_mask_px)
        contour = _largest_contour(m)
        if fabric == "towel":
            return self._towel(contour)
        return self._tshirt(contour)

    # ---- towel ----
    def _towel(self, contour: np.ndarray) -> KeypointSet:
        cfg = self.config
        names = KEYPOINT_NAMES["towel"]
        hull = cv2.convexHull(contour).reshape(-1, 2).astype(float)
        eps = 0.5
        while len(hull) > cfg.max_hull_vertices:
            hull = cv2.approxPolyDP(hull.astype(np.float32).reshape(-1, 1, 2), eps, True).reshape(-1, 2)
            eps *= 1.5
        if len(hull) < 4:
            return _none_visible("towel", names)
        combos = np.array(list(combinations(range(len(hull)), 4)))
        q = hull[combos]  # (C, 4, 2), hull order is cyclic so each combo is a simple polygon
        x, y = q[..., 0], q[..., 1]
        areas = 0.5 * np.abs((x * np.roll(y, -1, axis=1) - y * np.roll(x, -1, axis=1)).sum(axis=1))
        quad = q[int(np.argmax(areas))]
        quad_area = float(areas.max())
        fill = cv2.contourArea(contour) / max(quad_area, 1e-9)
        order = order_towel_corner_indices(quad)
        quad = quad[order]
        ang_err = np.abs(_interior_angles(quad) - np.pi / 2)
        fill_score = np.clip(1.0 - abs(1.0 - fill) / (1.0 - cfg.min_quad_fill), 0.0, 1.0)
        kps = []
        for i, name in enumerate(names):
            ang_score = float(np.clip(1.0 - ang_err[i] / cfg.max_corner_angle_error_rad, 0.0, 1.0))
            conf = float(np.sqrt(fill_score * ang_score))
            kps.append(Keypoint(name, (float(quad[i, 0]), float(quad[i, 1])), conf,
                                conf >= cfg.min_visible_confidence))
        return KeypointSet("towel", tuple(kps))

    # ---- T-shirt ----
    def _tshirt(self, contour: np.ndarray) -> KeypointSet:
        cfg = self.config
        names = KEYPOINT_NAMES["tshirt"]
        scale = float(np.sqrt(max(cv2.contourArea(contour), 1.0)))
        poly = cv2.approxPolyDP(contour, max(1.0, cfg.approx_eps_frac * scale), True)
        P = poly.reshape(-1, 2).astype(float)
        n = len(P)
        if n < 8:
            return _none_visible("tshirt", names)
        try:
            hull_idx = cv2.convexHull(poly, returnPoints=False, clockwise=False)
            hull_idx = np.sort(hull_idx.ravel()).reshape(-1, 1)  # defects need monotonic hull indices
            defects = cv2.convexityDefects(poly, hull_idx)
        except cv2.error:
            return _none_visible("tshirt", names)
        if defects is None:
            return _none_visible("tshirt", names)
        defects = defects.reshape(-1, 4)
        depth_frac = defects[:, 3] / 256.0 / scale
        deep = np.argsort(-depth_frac)
        if len(deep) < 2 or depth_frac[deep[1]] < cfg.min_armpit_depth_frac:
            return _none_visible("tshirt", names)
        (s1, e1, f1, _), (s2, e2, f2, _) = sorted([tuple(defects[deep[0]]), tuple(defects[deep[1]])])
        arm_conf = [float(min(1.0, depth_frac[deep[k]] / (2 * cfg.min_armpit_depth_frac))) for k in (0, 1)]
        if tuple(defects[deep[0]])[0] != s1:
            arm_conf = arm_conf[::-1]
        # Arcs between the two armpit defects: X = e1 -> s2, Y = e2 -> s1 (forward around P).
        arc_x, arc_y = _cyc(e1, s2, n), _cyc(e2, s1, n)

        def straightness(arc):
            pts = P[arc]
            length = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
            return np.linalg.norm(pts[-1] - pts[0]) / max(length, 1e-9)

        if straightness(arc_x) >= straightness(arc_y):
            hem, top = arc_x, arc_y
            # side A: armpit 1 (cuff end s1, waist end e1); side B: armpit 2 (waist end s2, cuff end e2)
            sides = [(f1, e1, s1, +1), (f2, s2, e2, -1)]
        else:
            hem, top = arc_y, arc_x
            sides = [(f1, s1, e1, -1), (f2, e2, s2, +1)]
        # The neck: the deepest lesser defect on the top arc, else the top arc's middle vertex.
        top_set = set(top[1:-1])
        neck = top[len(top) // 2]
        best = cfg.min_neck_depth_frac
        for s, e, f, d in defects:
            if f in top_set and d / 256.0 / scale >= best and f not in (f1, f2):
                neck, best = int(f), d / 256.0 / scale
        waist_mid = (P[hem[0]] + P[hem[-1]]) / 2
        up = P[neck] - waist_mid
        if np.linalg.norm(up) < 1e-6:
            return _none_visible("tshirt", names)
        right_dir = np.array([-up[1], up[0]])  # image-right when "up" points to the image top

        found = {}
        for (f, waist_i, cuff_end, direction), conf in zip(sides, arm_conf):
            # sleeve region: armpit -> cuff end -> along the top arc to the neck, walking away from the hem
            if direction == +1:  # walking backward from f to the neck
                region = _cyc(neck, f, n)[::-1]
            else:
                region = _cyc(f, neck, n)
            region = np.array(region)
            dist = np.linalg.norm(P[region] - P[f], axis=1)
            tip = int(np.argmax(dist))
            nb = [j for j in (tip - 1, tip + 1) if 0 <= j < len(region)]
            other = max(nb, key=lambda j: dist[j])
            cuff_mid = (P[region[tip]] + P[region[other]]) / 2
            cuff_top = max(tip, other)  # the cuff vertex nearer the neck along the region
            between = region[cuff_top + 1:-1]
            sh_conf, shoulder = 0.0, None
            if len(between):
                dd = _point_line_dist(P[between], P[region[cuff_top]], P[neck])
                k = int(np.argmax(dd))
                shoulder = P[between[k]]
                sh_conf = float(min(1.0, dd[k] / scale / (2 * cfg.min_shoulder_corner_frac)))
            side = "left" if np.dot(P[f] - waist_mid, right_dir) > 0 else "right"
            found[f"{side}_waist"] = (P[waist_i], conf)
            sleeve_conf = conf if dist[tip] / scale >= cfg.min_sleeve_frac else 0.0
            found[f"{side}_sleeve"] = (cuff_mid, sleeve_conf)
            found[f"{side}_shoulder"] = (shoulder, min(conf, sh_conf))
        if len(found) != 6:  # both armpits fell on the same side: not a T-shirt outline we understand
            return _none_visible("tshirt", names)
        kps = []
        for name in names:
            uv, conf = found[name]
            if uv is None:
                kps.append(Keypoint(name, (float("nan"), float("nan")), 0.0, False))
            else:
                kps.append(Keypoint(name, (float(uv[0]), float(uv[1])), conf, conf >= cfg.min_visible_confidence))
        return KeypointSet("tshirt", tuple(kps))


def _none_visible(fabric: str, names) -> KeypointSet:
    return KeypointSet(fabric, tuple(Keypoint(n, (float("nan"), float("nan")), 0.0, False) for n in names))
