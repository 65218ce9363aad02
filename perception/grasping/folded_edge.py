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
    edge_inset_px: float = 6.0  # fling grasps this far inside the outline's corners
    value: float = 10.0  # above every fling candidate of the geometric policy
    # the tree's override (a fling where Eq. 3 said quasi-static) stands down after this many
    # flings in a row, so a strip neither edge's fling opens does not take the whole budget
    max_flings_in_row: int = 2
    table_z_m: float = 0.0

    def __post_init__(self):
        if not 0 < self.min_rectangularity <= 1:
            raise ConfigError(f"min_rectangularity must be in (0, 1], got {self.min_rectangularity}")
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
        else:
            return None
        box = cv2.boxPoints(rect).astype(float)  # consecutive corners
        box_short = 0 if np.linalg.norm(box[1] - box[0]) < np.linalg.norm(box[2] - box[1]) else 1
        first = box_short if edge == "short" else 1 - box_short
        pts = outline.reshape(-1, 2).astype(float)
        corner = np.stack([pts[int(np.argmin(np.linalg.norm(pts - c, axis=1)))] for c in box])
        edges = tuple(np.stack([corner[i], corner[(i + 1) % 4]]) for i in (first, first + 2))
        return FoldedEdge(edge, float(shortfall), float(other), edges)

    def fling_candidates(self, frame: RGBDFrame, mask: np.ndarray,
                         last_fling_px: tuple[float, float] | None = None) -> list[GraspAction]:
        """Flings by each of the two edges of a diagnosed towel (none otherwise), the grasps moved
        ``edge_inset_px`` toward the towel's centre so the fingers close on cloth. With
        ``last_fling_px`` (the centre of the last fling's grasp line) the edge nearer it comes
        first: a towel flung by one short edge mostly lands with the strip at the other, the free
        end (development census 2010-2024: 9 of the 10 flings by one short edge that left a strip at one
        end only)."""
        found = self.diagnose(frame, mask)
        if found is None:
            return []
        centre = np.mean(np.concatenate(found.edges_px), axis=0)
        edges = list(found.edges_px)
        if last_fling_px is not None:
            edges.sort(key=lambda e: float(np.linalg.norm(e.mean(axis=0) - np.asarray(last_fling_px, float))))
        out = []
        for i, (a, b) in enumerate(edges):
            a, b = (p + self.config.edge_inset_px * (centre - p) / max(np.linalg.norm(centre - p), 1e-9)
                    for p in (a, b))
            mid, d = (a + b) / 2, b - a
            out.append(GraspAction("fling", (float(mid[0]), float(mid[1])), float(np.arctan2(d[1], d[0]) % np.pi),
                                   float(np.linalg.norm(d)), 0.0, value=self.config.value - 0.01 * i))
        return out
