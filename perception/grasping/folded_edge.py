"""A towel lying open but for a strip folded back along one edge, read from its outline.

The outline is then still a clean rectangle, one side of it shorter than the flat towel's by the
strip's width, the other not. Pick & place cannot unfold the strip: its two layers lie on each
other, and a pull at the outline takes the fold line and slides both. Flung by the edge opposite
the strip, the towel hangs with the strip at its bottom, where gravity opens it; flung by the
folded edge, the strip stays folded and more cloth folds under on landing (one fling from eight
such states each, docs/results/folded-edge-fling: along a short edge 0.881 -> 0.939 by the
unfolded edge, 0.719 by the folded one; along a long edge 0.852 -> 0.904 and 0.807). Which of the
two edges is folded the camera cannot tell (the layers lie at one height, the detector finds
corners at both ends), so both are offered, the edge the last fling held first (the strip mostly
forms at the free end).

A strip folded back along part of an edge only (deep at one end, none at the other) leaves the
outline's minimum-area rectangle at the flat size and cuts a sliver out of it along that edge.
Then the outline does tell which edge is folded, and only the fling by the edge opposite it is
offered.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from kinematics.camera import RGBDFrame
from kinematics.errors import ConfigError
from perception.grasping.base import GraspAction
from perception.mask import check_mask
from perception.registration import FlatTemplate, mask_points_m


@dataclass(frozen=True)
class FoldedEdgeConfig:
    """When a towel's outline counts as "open with a short edge folded back"."""

    enabled: bool = True
    min_rectangularity: float = 0.9  # the mask fills this much of its minimum-area rectangle
    # the long side this much (metres) or more short of the flat towel's: one mesh row of
    # the dry-run towel is 0.025 m
    min_shortfall_m: float = 0.02
    # ... while the other side is within this of its flat length (a corner turned under shortens both)
    max_other_shortfall_m: float = 0.015
    # which strips are diagnosed: along a short edge (the long side falls short), along a long edge
    # (the short side does)
    short_edges: bool = True
    long_edges: bool = True
    # Strips along part of an edge: the rectangle within max_other_shortfall_m of the flat size on
    # both sides, and the cloth missing from it (at least min_partial_area_m2, after an opening
    # that drops the outline's slivers) lying within partial_band_m of one edge for
    # min_partial_edge_fraction of its area and of no other edge for more than
    # max_partial_other_fraction (a corner turned under lies along two edges). Which edges:
    # "long", "short". Flung by the opposite edge, part of a long edge opened (8 development
    # states, 0.936 -> 0.966), part of a short one did not (4, 0.931 -> 0.881;
    # docs/results/folded-edge-fling), so by default only long edges.
    partial_strips: tuple[str, ...] = ("long",)
    partial_band_m: float = 0.08
    min_partial_area_m2: float = 0.004
    min_partial_edge_fraction: float = 0.85
    max_partial_other_fraction: float = 0.5
    edge_inset_px: float = 6.0  # fling grasps this far inside the outline's corners
    value: float = 10.0  # above every fling candidate of the geometric policy
    # the tree's override (a fling where Eq. 3 said quasi-static) stands down after this many
    # flings in a row, so a strip neither edge's fling opens does not take the whole budget
    max_flings_in_row: int = 2
    # The unfold gate may stay shut on a diagnosed strip for this many observations per episode
    # even above its bar (trees.gate.Unfolded), for the fling to open the strip before the fold.
    # Off (0): from eight strip states at 0.93-0.97 the towel ended folded 2 times of 8 with the
    # gate as it is and 2 of 8 with 2 holds, which cost up to two flings each
    # (docs/results/folded-edge-gate).
    gate_holds: int = 0
    table_z_m: float = 0.0

    def __post_init__(self):
        if not 0 < self.min_rectangularity <= 1:
            raise ConfigError(f"min_rectangularity must be in (0, 1], got {self.min_rectangularity}")
        if not set(self.partial_strips) <= {"short", "long"}:
            raise ConfigError(f"partial_strips must name 'short' and/or 'long' edges, got {self.partial_strips!r}")
        if not isinstance(self.gate_holds, int) or isinstance(self.gate_holds, bool) or self.gate_holds < 0:
            raise ConfigError(f"gate_holds must be a non-negative integer, got {self.gate_holds!r}")
        if not isinstance(self.max_flings_in_row, int) or self.max_flings_in_row < 1:
            raise ConfigError(f"max_flings_in_row must be a positive integer, got {self.max_flings_in_row!r}")
        if not (self.min_shortfall_m > 0 and self.max_other_shortfall_m >= 0 and self.edge_inset_px >= 0):
            raise ConfigError("min_shortfall_m must be > 0, max_other_shortfall_m and edge_inset_px >= 0")


@dataclass(frozen=True)
class FoldedEdge:
    """The diagnosis: which edges may hold the strip ("short" or "long"), how much shorter the side
    across them is, and those two edges of the outline (each as its two corners in pixels)."""

    edge: str
    shortfall_m: float
    other_shortfall_m: float
    edges_px: tuple[np.ndarray, np.ndarray]  # (2, 2, 2): edge, end, uv
    # which of edges_px holds the strip, where the outline tells (a strip along part of an edge;
    # shortfall_m is then how deep the missing cloth reaches in from the edge); None: either
    folded: int | None = None


def flat_sides_m(template: FlatTemplate) -> tuple[float, float] | None:
    """(long, short) sides of the flat towel's minimum-area rectangle on the table, or None when the
    template carries no outline."""
    if template.outline_m is None or len(template.outline_m) < 3:
        return None
    (_, (w, h), _) = cv2.minAreaRect(np.asarray(template.outline_m, dtype=np.float32))
    return max(w, h), min(w, h)


class FoldedEdgeDetector:
    """Diagnoses the folded short edge and proposes the flings that open it."""

    def __init__(self, template: FlatTemplate, config: FoldedEdgeConfig | None = None):
        self.config = config or FoldedEdgeConfig()
        self.flat = flat_sides_m(template) if template.fabric == "towel" else None

    def diagnose(self, frame: RGBDFrame, mask: np.ndarray) -> FoldedEdge | None:
        cfg = self.config
        if not cfg.enabled or self.flat is None:
            return None
        m = check_mask(mask, shape=frame.depth_m.shape, min_pixels=50)
        contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        outline = max(contours, key=cv2.contourArea)
        rect = cv2.minAreaRect(outline)
        (w, h) = rect[1]
        if w * h <= 0 or m.sum() / (w * h) < cfg.min_rectangularity:
            return None
        # sides measured as the template's are (the cloth pixels on the table), so the two agree on a flat towel
        now = mask_points_m(m, frame.camera, table_z_m=cfg.table_z_m)
        (_, (wm, hm), _) = cv2.minAreaRect(now.astype(np.float32))
        long_m, short_m = max(wm, hm), min(wm, hm)
        long_short, short_short = self.flat[0] - long_m, self.flat[1] - short_m
        if cfg.short_edges and long_short >= cfg.min_shortfall_m and abs(short_short) <= cfg.max_other_shortfall_m:
            edge, shortfall, other = "short", long_short, short_short
        elif cfg.long_edges and short_short >= cfg.min_shortfall_m and abs(long_short) <= cfg.max_other_shortfall_m:
            edge, shortfall, other = "long", short_short, long_short
        elif (cfg.partial_strips and abs(long_short) <= cfg.max_other_shortfall_m
              and abs(short_short) <= cfg.max_other_shortfall_m):
            return self._partial(m, rect, outline, (long_m * short_m) / (w * h))
        else:
            return None
        box = cv2.boxPoints(rect).astype(float)  # consecutive corners
        box_short = 0 if np.linalg.norm(box[1] - box[0]) < np.linalg.norm(box[2] - box[1]) else 1
        first = box_short if edge == "short" else 1 - box_short
        pts = outline.reshape(-1, 2).astype(float)
        corner = np.stack([pts[int(np.argmin(np.linalg.norm(pts - c, axis=1)))] for c in box])
        edges = tuple(np.stack([corner[i], corner[(i + 1) % 4]]) for i in (first, first + 2))
        return FoldedEdge(edge, float(shortfall), float(other), edges)

    def _partial(self, m: np.ndarray, rect, outline: np.ndarray, m2_per_px: float) -> FoldedEdge | None:
        """A strip folded back along part of one edge of a rectangle at the flat size: the cloth
        missing from the rectangle lies along that edge alone."""
        cfg = self.config
        box = cv2.boxPoints(rect).astype(float)
        inside = np.zeros(m.shape, np.uint8)
        cv2.fillPoly(inside, [np.round(box).astype(np.int32)], 1)
        missing = (inside.astype(bool) & ~m).astype(np.uint8)
        missing = cv2.morphologyEx(missing, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
        n, labels, stats, _ = cv2.connectedComponentsWithStats(missing, connectivity=8)
        if n < 2:
            return None
        biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        if stats[biggest, cv2.CC_STAT_AREA] * m2_per_px < cfg.min_partial_area_m2:
            return None
        vs, us = np.nonzero(labels == biggest)
        pts = np.column_stack([us, vs]).astype(float)
        band_px = cfg.partial_band_m / np.sqrt(m2_per_px)
        dist = []
        for i in range(4):
            a, b = box[i], box[(i + 1) % 4]
            d = (b - a) / np.linalg.norm(b - a)
            rel = pts - a
            dist.append(np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]))  # distance to the edge's line
        near = [float(np.mean(di <= band_px)) for di in dist]
        best = int(np.argmax(near))
        if near[best] < cfg.min_partial_edge_fraction or any(
                f > cfg.max_partial_other_fraction for i, f in enumerate(near) if i != best):
            return None
        lengths = [np.linalg.norm(box[(i + 1) % 4] - box[i]) for i in range(4)]
        kind = "short" if lengths[best] <= lengths[(best + 1) % 4] else "long"
        if kind not in cfg.partial_strips or not (cfg.short_edges if kind == "short" else cfg.long_edges):
            return None
        outline_pts = outline.reshape(-1, 2).astype(float)
        corner = np.stack([outline_pts[int(np.argmin(np.linalg.norm(outline_pts - c, axis=1)))] for c in box])
        opposite = (best + 2) % 4
        edges = (np.stack([corner[opposite], corner[(opposite + 1) % 4]]),
                 np.stack([corner[best], corner[(best + 1) % 4]]))
        depth_m = float(np.percentile(dist[best], 95)) * np.sqrt(m2_per_px)
        return FoldedEdge(kind, depth_m, 0.0, edges, folded=1)

    def fling_candidates(self, frame: RGBDFrame, mask: np.ndarray,
                         last_fling_px: tuple[float, float] | None = None) -> list[GraspAction]:
        """Flings by each of the two edges of a diagnosed towel (none otherwise), the grasps moved
        ``edge_inset_px`` toward the towel's centre so the fingers close on cloth. With
        ``last_fling_px`` (the centre of the last fling's grasp line) the edge nearer it comes
        first: a towel flung by one short edge mostly lands with the strip at the other, the free
        end (development census 2010-2024: 9 of the 10 flings by one short edge that left a strip at one
        end only)."""
        found = self.diagnose(frame, mask)
        return [] if found is None else self.flings(found, last_fling_px)

    def flings(self, found: FoldedEdge, last_fling_px: tuple[float, float] | None = None) -> list[GraspAction]:
        """``fling_candidates`` for a diagnosis already made."""
        centre = np.mean(np.concatenate(found.edges_px), axis=0)
        edges = list(found.edges_px)
        if found.folded is not None:
            # the outline tells which edge holds the strip: flung by it, more cloth folds under
            edges = [found.edges_px[1 - found.folded]]
        elif last_fling_px is not None:
            edges.sort(key=lambda e: float(np.linalg.norm(e.mean(axis=0) - np.asarray(last_fling_px, float))))
        out = []
        for i, (a, b) in enumerate(edges):
            a, b = (p + self.config.edge_inset_px * (centre - p) / max(np.linalg.norm(centre - p), 1e-9)
                    for p in (a, b))
            mid, d = (a + b) / 2, b - a
            out.append(GraspAction("fling", (float(mid[0]), float(mid[1])), float(np.arctan2(d[1], d[0]) % np.pi),
                                   float(np.linalg.norm(d)), 0.0, value=self.config.value - 0.01 * i))
        return out
