"""A geometric grasp-policy baseline from the fabric mask (and keypoints), no learning.

- fling: with keypoints, both ends of one garment edge first (adjacent towel corners, the
  T-shirt's shoulders or hem corners); then lines through the mask centroid, the principal axis first, then its perpendicular, then
  other angles by the cloth's span; ``width_px=None`` so the grasps sit at the mask's extremes on
  the line (DextAIRity's rule, which the fling skill applies to the same mask).
- towel corners detected well inside the mask count as undetected (``towel_corners``).
- pick_place: with towel keypoints where exactly one corner is missing (folded over or under),
  first the cloth nearest the corner's expected place (the parallelogram of the other three) is
  pulled out to it; then the mask points farthest from the centroid (one per direction), pulled
  outward along centroid -> point; a cloth off the view centre prefers pulls back toward it.
- pick_drag (FabricFolding): one grasp holds the cloth near the mask centre, the other pulls an
  edge point away from the centre. With T-shirt keypoints the side whose sleeve is missing or
  shorter than its flat length is dragged first.

Every candidate is checked before it is returned: grasp pixels on the cloth (after an inset from
the edge), inside the image, and accepted by the caller's reachability test; invalid ones are
dropped. Perception does not import skills, so reachability arrives from the caller as a boolean
(H, W) image or a callable mapping (N, 2) pixels to (N,) bools.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Union

import cv2
import numpy as np

from kinematics.camera import RGBDFrame
from kinematics.errors import ConfigError, PerceptionError
from perception.grasping.base import PRIMITIVES, GraspAction
from perception.keypoints.base import KeypointSet
from perception.grasping.towel_corners import drop_interior_corners, outline_corners
from perception.keypoints.ordering import missing_towel_corner
from perception.mask import check_mask
from perception.registration import mask_heights_m

Reachability = Union[np.ndarray, Callable[[np.ndarray], np.ndarray], None]


@dataclass(frozen=True)
class GeometricGraspConfig:
    n_fling_angles: int = 8  # angles tried over [0, pi) besides the principal axis and its normal
    edge_inset_px: float = 4.0  # grasp this far inside the mask edge, so the fingers close on cloth
    min_fling_width_px: float = 40.0
    pull_px: float = 40.0  # pick & place pull distance
    corner_overshoot_frac: float = 0.1  # a missing corner's pull goes this much past its expected place
    min_pick_separation_rad: float = np.deg2rad(30)  # between pick & place candidates around the centroid
    # pick & place value += recentre_weight * cos(pull, toward the view centre), scaled up to full
    # weight as the cloth's centre lies up to recentre_scale_px off the view centre
    recentre_weight: float = 1.0
    recentre_scale_px: float = 80.0
    min_drag_width_px: float = 60.0  # hold and drag grasps at least this far apart (arm clearance)
    # pick & drag: a sleeve shorter than this fraction of its flat length (or of the other sleeve's)
    # counts as tucked
    sleeve_ratio_threshold: float = 0.85
    flat_sleeve_length_px: float | None = None
    min_mask_px: int = 50
    # A towel corner detected deeper than this inside the cloth is taken as undetected: it marks the
    # fold of a corner turned under (dev seed 2004 at 0.927: corner4 ~29 px inside), so it is
    # neither a fling grasp nor a corner to infer the missing one from. None: corners as detected.
    corner_max_inside_px: float | None = 12.0
    # A towel whose mask fills at least this much of its minimum-area rectangle lies open, and its
    # outline's corners stand in for undetected ones in the edge flings (``outline_corners``).
    # Without them a towel at 0.83 with two corners undetected was flung by the mask extremes on
    # its principal axis, i.e. by the middles of its short edges, and landed folded in half
    # (development seeds 2000, 2001: 0.832 -> 0.466, 0.863 -> 0.472). None: keypoints only.
    outline_corner_rectangularity: float | None = 0.85
    same_edge_px: float = 20.0  # an outline edge whose ends lie this near a detected edge's is that edge
    # The T-shirt edge a fling holds first when both are detected: "waist" (the hem corners),
    # "shoulders", or None (the wider). Held by the hem corners the body lands open more often
    # (one fling from crumpled: mean coverage 0.62 against 0.51, docs/results/tshirt-fling-edge).
    tshirt_fling_first: str | None = "waist"
    # Two-arm pulls of a towel lying open (its mask fills edge_pull_rectangularity of its minimum-
    # area rectangle): both ends of one outline edge carried edge_pull_px outward along the edge's
    # normal, edges with more raised cloth (above edge_pull_raised_m, within edge_pull_band_px
    # inside them) first; e.g. 30.0. Off (None) by default: one pull straightens a pleat along the
    # edge, but over whole episodes fewer towels were folded with them on (4 of 15 against 7 of 15,
    # docs/results/census-towel-crumpled).
    edge_pull_px: float | None = None
    edge_pull_rectangularity: float = 0.8
    edge_pull_inset_px: float = 8.0
    edge_pull_band_px: float = 40.0
    edge_pull_raised_m: float = 0.01

    def __post_init__(self):
        if self.tshirt_fling_first not in (None, "waist", "shoulders"):
            raise ConfigError(f"tshirt_fling_first must be 'waist', 'shoulders' or None, got {self.tshirt_fling_first!r}")
        if self.n_fling_angles < 0 or self.edge_inset_px < 0 or self.pull_px <= 0:
            raise ConfigError("n_fling_angles and edge_inset_px must be >= 0, pull_px > 0")
        if self.corner_max_inside_px is not None and not (np.isfinite(self.corner_max_inside_px)
                                                          and self.corner_max_inside_px >= 0):
            raise ConfigError(f"corner_max_inside_px must be >= 0 or None, got {self.corner_max_inside_px!r}")
        if not 0 < self.sleeve_ratio_threshold <= 1:
            raise ConfigError(f"sleeve_ratio_threshold must be in (0, 1], got {self.sleeve_ratio_threshold}")


# Keypoint pairs that are the two ends of one garment edge (towel corners are in outline order).
_EDGE_PAIRS = {
    "towel": (("corner1", "corner2"), ("corner2", "corner3"), ("corner3", "corner4"), ("corner4", "corner1")),
    "tshirt": (("left_shoulder", "right_shoulder"), ("left_waist", "right_waist")),
}


def _unit(a: float) -> np.ndarray:
    return np.array([np.cos(a), np.sin(a)])


class MaskGeometry:
    """Centroid, principal axis and ray extremes of one fabric mask."""

    def __init__(self, mask: np.ndarray):
        self.mask = mask
        self.h, self.w = mask.shape
        vs, us = np.nonzero(mask)
        self.centroid = np.array([us.mean(), vs.mean()])
        cov = np.cov(np.stack([us, vs]).astype(float)) if len(us) > 1 else np.eye(2)
        evals, evecs = np.linalg.eigh(cov)
        major = evecs[:, int(np.argmax(evals))]
        self.principal_angle_rad = float(np.arctan2(major[1], major[0]) % np.pi)
        self.elongation = float(np.sqrt(max(evals.max(), 1e-9) / max(evals.min(), 1e-9)))
        self.area_px = int(len(us))

    def on_cloth(self, uv: np.ndarray) -> np.ndarray:
        uv = np.atleast_2d(uv)
        u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
        inside = (u >= 0) & (u < self.w) & (v >= 0) & (v < self.h)
        out = np.zeros(len(uv), dtype=bool)
        out[inside] = self.mask[v[inside], u[inside]]
        return out

    def ray_extreme(self, origin: np.ndarray, direction: np.ndarray, inset_px: float) -> np.ndarray | None:
        """The farthest cloth pixel from ``origin`` along ``direction``, moved ``inset_px`` back
        toward the origin and then further until it lies on cloth; None if the ray meets no cloth."""
        t_max = float(np.hypot(self.w, self.h))
        ts = np.arange(0.0, t_max, 1.0)
        pts = origin + ts[:, None] * direction
        hit = self.on_cloth(pts)
        if not hit.any():
            return None
        t_far = ts[np.nonzero(hit)[0][-1]]
        for t in np.arange(t_far - inset_px, -0.5, -1.0):
            p = origin + max(t, 0.0) * direction
            if self.on_cloth(p)[0]:
                return p
        return None


class GeometricGraspPolicy:
    """Implements ``GraspPolicy`` from mask geometry; ``reachable`` filters grasp/place pixels."""

    name = "geometric_mask_extremes"

    def __init__(self, config: GeometricGraspConfig | None = None, reachable: Reachability = None):
        self.config = config or GeometricGraspConfig()
        if reachable is not None and not callable(reachable):
            r = np.asarray(reachable)
            if r.ndim != 2 or r.dtype != bool:
                raise ConfigError(f"reachable must be a bool (H, W) image or a callable, got {r.dtype} {r.shape}")
        self._reachable = reachable

    def candidates(self, frame: RGBDFrame | None, mask: np.ndarray, primitive: str,
                   keypoints: KeypointSet | None = None, k: int = 5) -> list[GraspAction]:
        if primitive not in PRIMITIVES:
            raise PerceptionError(f"unknown primitive {primitive!r}; known: {PRIMITIVES}")
        if k < 1:
            raise ConfigError(f"k must be >= 1, got {k}")
        shape = None if frame is None else frame.depth_m.shape
        geo = MaskGeometry(check_mask(mask, shape=shape, min_pixels=self.config.min_mask_px))
        if keypoints is not None and self.config.corner_max_inside_px is not None:
            keypoints = drop_interior_corners(keypoints, geo.mask, self.config.corner_max_inside_px)
        if primitive == "fling":
            edges = self._fling_edges(geo, keypoints)
            acts = edges + self._fling_outline_edges(geo, keypoints, edges) + self._fling(geo)
        elif primitive == "pick_place":
            acts = (self._missing_corner_pulls(geo, keypoints) + self._edge_pulls(frame, geo, keypoints)
                    + self._pick_place(geo, self._view_centre(frame, geo)))
        else:
            acts = self._pick_drag(geo, keypoints)
        acts.sort(key=lambda a: -a.value)
        return acts[:k]

    def reachable(self, uv: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        h, w = shape
        inside = (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)
        if self._reachable is None:
            return inside
        if callable(self._reachable):
            r = np.asarray(self._reachable(uv), dtype=bool).reshape(-1)
            if r.shape != (len(uv),):
                raise PerceptionError(f"reachability callable returned shape {r.shape} for {len(uv)} pixels")
            return inside & r
        img = np.asarray(self._reachable)
        if img.shape != tuple(shape):
            raise PerceptionError(f"reachability image {img.shape} does not match the mask {tuple(shape)}")
        out = np.zeros(len(uv), dtype=bool)
        u, v = np.round(uv[inside, 0]).astype(int), np.round(uv[inside, 1]).astype(int)
        out[inside] = img[v, u]
        return out

    # ---- fling ----
    def _fling_edges(self, geo: MaskGeometry, kps: KeypointSet | None, base_value: float = 4.0) -> list[GraspAction]:
        """Flings holding both ends of one garment edge, from detected keypoints: the two
        farthest-apart points through the centre usually are diagonal corners, and a cloth flung
        by its diagonal lands as a triangle (dry-run: 0.31 -> 0.36 coverage; adjacent
        corners 0.31 -> 0.83). Each end is pulled inward toward the mask centre onto cloth."""
        cfg = self.config
        if kps is None or kps.fabric not in _EDGE_PAIRS:
            return []
        first = {"waist": "left_waist", "shoulders": "left_shoulder"}.get(cfg.tshirt_fling_first)
        ends = []
        for a, b in _EDGE_PAIRS[kps.fabric]:
            pa, pb = kps.uv(a), kps.uv(b)
            if pa is None or pb is None:
                continue
            pa, pb = self._inward_on_cloth(geo, pa), self._inward_on_cloth(geo, pb)
            if pa is None or pb is None:
                continue
            width = float(np.linalg.norm(pb - pa))
            if width < cfg.min_fling_width_px or not self.reachable(np.stack([pa, pb]), geo.mask.shape).all():
                continue
            ends.append((pa, pb, width, 1.0 if a == first else 0.0))
        if not ends:
            return []
        wmax = max(w for _, _, w, _ in ends)
        out = []
        for pa, pb, width, bonus in ends:
            mid, d = (pa + pb) / 2, pb - pa
            # above every centre line (bonus <= 2, value <= 3); the preferred edge, then the wider
            out.append(GraspAction("fling", (float(mid[0]), float(mid[1])), float(np.arctan2(d[1], d[0]) % np.pi),
                                   width, 0.0, value=base_value + bonus + width / wmax))
        return out

    def _fling_outline_edges(self, geo: MaskGeometry, kps: KeypointSet | None,
                             detected_edges: list[GraspAction] = ()) -> list[GraspAction]:
        """Edge flings of an open towel from its outline's four corners (``outline_corners``), so
        the towel is held by one edge, not by its middle: where the detected corners give no edge,
        and after the detected edges where they give some, since those may all lie out of the arms'
        reach (one detected edge along the image's v axis is: the centre line taken instead held the
        towel by the middles of its short edges and laid it folded in half,
        docs/results/census-towel-crumpled). Edges a detected one already holds are left out."""
        rect = self.config.outline_corner_rectangularity
        if kps is None or kps.fabric != "towel" or rect is None:
            return []
        stand_in = outline_corners(geo.mask, rect)
        if stand_in is None:
            return []
        tol = self.config.same_edge_px
        taken = [line_grasp_pixels(a) for a in detected_edges]
        out = []
        for a in self._fling_edges(geo, stand_in, base_value=3.0):
            p1, p2 = line_grasp_pixels(a)
            if any(min(max(np.linalg.norm(p1 - q1), np.linalg.norm(p2 - q2)),
                       max(np.linalg.norm(p1 - q2), np.linalg.norm(p2 - q1))) < tol for q1, q2 in taken):
                continue
            out.append(a)
        return out

    def _inward_on_cloth(self, geo: MaskGeometry, p: np.ndarray) -> np.ndarray | None:
        """``p`` moved ``edge_inset_px`` toward the mask centre, then further until on cloth."""
        to_c = geo.centroid - p
        dist = float(np.linalg.norm(to_c))
        if dist < 1e-6:
            return p if geo.on_cloth(p)[0] else None
        step = to_c / dist
        for t in np.arange(min(self.config.edge_inset_px, dist), dist, 1.0):
            q = p + t * step
            if geo.on_cloth(q)[0]:
                return q
        return None

    def _fling(self, geo: MaskGeometry) -> list[GraspAction]:
        cfg = self.config
        a0 = geo.principal_angle_rad
        angles = [(a0, 2.0), ((a0 + np.pi / 2) % np.pi, 1.5)]
        for a in np.arange(cfg.n_fling_angles) * np.pi / max(cfg.n_fling_angles, 1):
            if min(abs((a - b + np.pi / 2) % np.pi - np.pi / 2) for b, _ in angles) > np.deg2rad(5):
                angles.append((float(a), 0.0))
        out, widths = [], []
        for a, bonus in angles:
            d = _unit(a)
            p1, p2 = geo.ray_extreme(geo.centroid, -d, cfg.edge_inset_px), geo.ray_extreme(geo.centroid, d,
                                                                                           cfg.edge_inset_px)
            if p1 is None or p2 is None:
                continue
            width = float(np.linalg.norm(p2 - p1))
            if width < cfg.min_fling_width_px or not self.reachable(np.stack([p1, p2]), geo.mask.shape).all():
                continue
            widths.append(width)
            out.append((a, bonus, width))
        if not out:
            return []
        wmax = max(widths)
        c = (float(geo.centroid[0]), float(geo.centroid[1]))
        # principal axis, then its normal, then the rest by span: bonus dominates, span breaks ties
        return [GraspAction("fling", c, float(a), None, 0.0, value=bonus + width / wmax) for a, bonus, width in out]

    # ---- pick & place ----
    @staticmethod
    def _view_centre(frame: RGBDFrame | None, geo: MaskGeometry) -> np.ndarray:
        """The pixel over the workspace centre: the overhead camera's principal point."""
        if frame is None:
            return np.array([(geo.w - 1) / 2, (geo.h - 1) / 2])
        return np.array([frame.camera.cx_px, frame.camera.cy_px], dtype=float)

    def _pick_place(self, geo: MaskGeometry, view_centre: np.ndarray) -> list[GraspAction]:
        cfg = self.config
        # A cloth off the workspace centre is pulled back toward it: pulling outward on its far
        # side walks it out of the arms' reach and the camera's view (seen: crumpled towel seed 0,
        # two pulls toward the image's bottom edge, then no fling grasp reachable).
        off = view_centre - geo.centroid
        off_norm = float(np.linalg.norm(off))
        toward = off / off_norm if off_norm > 1e-6 else np.zeros(2)
        pull_weight = cfg.recentre_weight * min(1.0, off_norm / max(cfg.recentre_scale_px, 1e-6))
        contours, _ = cv2.findContours(geo.mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        pts = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(float)
        rel = pts - geo.centroid
        dist = np.linalg.norm(rel, axis=1)
        ang = np.arctan2(rel[:, 1], rel[:, 0])
        dmax = float(dist.max())
        chosen, out = [], []
        for i in np.argsort(-dist):
            if any(abs((ang[i] - a + np.pi) % (2 * np.pi) - np.pi) < cfg.min_pick_separation_rad for a in chosen):
                continue
            chosen.append(ang[i])
            d = rel[i] / max(dist[i], 1e-9)
            pick = geo.ray_extreme(geo.centroid, d, cfg.edge_inset_px)
            if pick is None:
                continue
            place = pick + cfg.pull_px * d
            if not self.reachable(np.stack([pick, place]), geo.mask.shape).all():
                continue
            out.append(GraspAction("pick_place", (float(pick[0]), float(pick[1])), float(np.arctan2(d[1], d[0])),
                                   cfg.pull_px, 0.0, value=float(dist[i] / dmax + pull_weight * (d @ toward))))
            if len(chosen) >= int(2 * np.pi / cfg.min_pick_separation_rad):
                break
        return out

    def _edge_pulls(self, frame: RGBDFrame | None, geo: MaskGeometry, kps: KeypointSet | None) -> list[GraspAction]:
        """Both ends of each outline edge of an open towel pulled out together (``edge_pull_px``),
        ranked between the missing-corner pulls (3) and the one-arm outward pulls (<= 2)."""
        cfg = self.config
        if cfg.edge_pull_px is None or kps is None or kps.fabric != "towel":
            return []
        outline = outline_corners(geo.mask, cfg.edge_pull_rectangularity)
        if outline is None:
            return []
        corners = np.stack([outline.uv(f"corner{i}") for i in range(1, 5)])
        centre = corners.mean(axis=0)
        raised = self._raised_points(frame, geo)
        scored = []
        for i in range(4):
            a, b = corners[i], corners[(i + 1) % 4]
            t = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
            n = np.array([-t[1], t[0]])
            if n @ ((a + b) / 2 - centre) < 0:
                n = -n
            pa, pb = (p + cfg.edge_pull_inset_px * (centre - p) / max(float(np.linalg.norm(centre - p)), 1e-9)
                      for p in (a, b))
            if not (geo.on_cloth(np.stack([pa, pb])).all()
                    and self.reachable(np.stack([pa, pb, pa + cfg.edge_pull_px * n, pb + cfg.edge_pull_px * n]),
                                       geo.mask.shape).all()):
                continue
            near = 0.0
            if raised is not None and len(raised):
                along = (raised - a) @ t
                depth = (raised - a) @ -n
                near = float(np.sum((along >= 0) & (along <= np.linalg.norm(b - a)) & (depth >= 0)
                                    & (depth <= cfg.edge_pull_band_px)))
            scored.append((near, float(np.linalg.norm(b - a)), pa, pb, n))
        if not scored:
            return []
        top_near = max(x[0] for x in scored) or 1.0
        top_len = max(x[1] for x in scored)
        # A towel off the view centre has its edge toward the centre pulled first: pulls that do
        # not straighten it slide it, and the same edge pulled again walks it out of reach.
        toward, weight = self._toward_centre(frame, geo)
        return [GraspAction("pick_place", (float(pa[0]), float(pa[1])), float(np.arctan2(n[1], n[0])),
                            float(cfg.edge_pull_px), 0.0,
                            value=2.3 + 0.4 * near / top_near + 0.1 * length / top_len + 0.2 * weight * (n @ toward),
                            pair_px=(float(pb[0]), float(pb[1])))
                for near, length, pa, pb, n in scored]

    def _toward_centre(self, frame: RGBDFrame | None, geo: MaskGeometry) -> tuple[np.ndarray, float]:
        """The unit direction from the cloth's centroid to the view centre, and a weight rising from
        0 to 1 as the cloth lies up to ``recentre_scale_px`` off it."""
        cfg = self.config
        off = self._view_centre(frame, geo) - geo.centroid
        norm = float(np.linalg.norm(off))
        toward = off / norm if norm > 1e-6 else np.zeros(2)
        return toward, min(1.0, norm / max(cfg.recentre_scale_px, 1e-6))

    def _raised_points(self, frame: RGBDFrame | None, geo: MaskGeometry, stride_px: int = 2) -> np.ndarray | None:
        """Pixels (u, v) of cloth standing above ``edge_pull_raised_m`` (a ridge or a layer on top),
        from the depth image; None without one."""
        if frame is None or frame.depth_m is None:
            return None
        vs, us = np.nonzero(geo.mask[::stride_px, ::stride_px])  # the order mask_heights_m uses
        uv = np.stack([us * stride_px, vs * stride_px], axis=1).astype(float)
        z = mask_heights_m(geo.mask, frame.depth_m, frame.camera, stride_px)
        return uv[z > self.config.edge_pull_raised_m]

    def _missing_corner_pulls(self, geo: MaskGeometry, kps: KeypointSet | None) -> list[GraspAction]:
        """A towel whose corners were found but one: pull the cloth at the fold out to where that
        corner belongs. Without it a mild towel with one corner folded under kept failing the gate
        while the outward pulls moved the other corners (dry-run, mild seed 1: 0.96 -> 0.65 in 5)."""
        lost = None if kps is None else missing_towel_corner(kps)
        if lost is None:
            return []
        _, target = lost
        pick = self._nearest_cloth(geo, target)
        d = target - pick
        dist = float(np.linalg.norm(d))
        if dist < self.config.edge_inset_px:
            return []  # the cloth already reaches it: nothing is folded there
        pick = pick - self.config.edge_inset_px * d / dist  # inside the edge, so the fingers close on cloth
        place = target + self.config.corner_overshoot_frac * (target - pick)
        if not self.reachable(np.stack([pick, place]), geo.mask.shape).all():
            return []
        # Outranks every outward pull (their values are at most 1 + recentre_weight).
        return [GraspAction("pick_place", (float(pick[0]), float(pick[1])), float(np.arctan2(d[1], d[0])),
                            float(np.linalg.norm(place - pick)), 0.0, value=2.0 + self.config.recentre_weight)]

    # ---- pick & drag ----
    def _pick_drag(self, geo: MaskGeometry, keypoints: KeypointSet | None) -> list[GraspAction]:
        cfg = self.config
        hold = geo.centroid if geo.on_cloth(geo.centroid)[0] else self._nearest_cloth(geo, geo.centroid)
        directions = self._drag_directions(geo, keypoints)
        out = []
        for direction, value in directions:
            drag = geo.ray_extreme(hold, direction, cfg.edge_inset_px)
            if drag is None:
                continue
            width = float(np.linalg.norm(drag - hold))
            if width < cfg.min_drag_width_px or not self.reachable(np.stack([hold, drag]), geo.mask.shape).all():
                continue
            mid = (hold + drag) / 2
            # the first grasp (mid - width/2 along the angle) holds, the second is dragged outward
            out.append(GraspAction("pick_drag", (float(mid[0]), float(mid[1])),
                                   float(np.arctan2(direction[1], direction[0])), width, 0.0, value=value))
        return out

    def _drag_directions(self, geo: MaskGeometry, kps: KeypointSet | None) -> list[tuple[np.ndarray, float]]:
        """Directions from the mask centre to drag along, with a priority value each."""
        cfg = self.config
        generic = [(_unit(geo.principal_angle_rad), 0.2), (-_unit(geo.principal_angle_rad), 0.2),
                   (_unit(geo.principal_angle_rad + np.pi / 2), 0.1), (-_unit(geo.principal_angle_rad + np.pi / 2), 0.1)]
        if kps is None or kps.fabric != "tshirt":
            return generic
        sides = {}
        for side in ("left", "right"):
            sh, sl = kps.uv(f"{side}_shoulder"), kps.uv(f"{side}_sleeve")
            sides[side] = (sh, None if sh is None or sl is None else float(np.linalg.norm(sl - sh)))
        lengths = [l for _, l in sides.values() if l is not None]
        ref = cfg.flat_sleeve_length_px or (max(lengths) if lengths else None)
        out = []
        for side, (sh, length) in sides.items():
            if sh is None:
                continue  # without the shoulder we do not know which way that sleeve lies
            ratio = 0.0 if length is None else (length / ref if ref else 1.0)
            if ratio >= cfg.sleeve_ratio_threshold:
                continue
            d = sh - geo.centroid
            if np.linalg.norm(d) < 1e-6:
                continue
            out.append((d / np.linalg.norm(d), 1.0 + (1.0 - ratio)))
        return out + generic

    @staticmethod
    def _nearest_cloth(geo: MaskGeometry, p: np.ndarray) -> np.ndarray:
        vs, us = np.nonzero(geo.mask)
        i = int(np.argmin((us - p[0]) ** 2 + (vs - p[1]) ** 2))
        return np.array([us[i], vs[i]], dtype=float)


def line_grasp_pixels(action: GraspAction, mask: np.ndarray | None = None,
                      inset_px: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The two grasp pixels of a fling / pick & drag action: ``width_px`` apart on its line, or at
    the mask's extremes on that line when ``width_px`` is None (then ``mask`` is required)."""
    if action.primitive == "pick_place":
        raise PerceptionError("pick_place has one grasp pixel (center_px); this is for line grasps")
    c, d = np.asarray(action.center_px, dtype=float), _unit(action.angle_rad)
    if action.width_px is not None:
        return c - action.width_px / 2 * d, c + action.width_px / 2 * d
    if mask is None:
        raise PerceptionError("width_px is None (grasp at the mask extremes): pass the fabric mask")
    geo = MaskGeometry(check_mask(mask))
    p1, p2 = geo.ray_extreme(c, -d, inset_px), geo.ray_extreme(c, d, inset_px)
    if p1 is None or p2 is None:
        raise PerceptionError(f"the line through {action.center_px} at {action.angle_rad:.2f} rad misses the cloth")
    return p1, p2
