"""A cloth partly out of the overhead camera's view: where the image border cuts its mask, and the
pick & place that carries the visible cloth back toward the view centre.

A mask with cloth on an image border row or column goes on past the edge of the view, so that
coverage, keypoints and the outline all measure only the part in view (``view_cut``).
``plan_recentre`` proposes the carry. How much cloth lies beyond the border cannot be seen, so
the carry centres the visible part along each cut axis, which leaves the hidden part half the free
room of the view to come into; at least ``min_shift_fraction`` of the image, and never so far that
the leading edge comes closer than ``margin_fraction`` to the opposite border. The tree observes
again and carries again while the mask is still cut. The picks lie on the leading side of the
visible cloth (the side toward the centre), so the rest trails behind the gripper over the table
instead of being pushed into a pile, ``pick_inset_px`` inside the cloth's edge, where the fingers
close on cloth rather than on its edge. The candidate with two picks comes first: two grippers
carry the leading edge as a whole, where one would turn the cloth about its pick.

Image space only (pixels, the mask): reach and clearance are the caller's to check.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from kinematics.errors import ConfigError
from perception.grasping.base import GraspAction
from perception.mask import check_mask

SIDES = ("top", "bottom", "left", "right")


@dataclass(frozen=True)
class ViewCut:
    """The image borders a cloth mask runs into, and how many mask pixels lie on each."""

    sides: tuple[str, ...]  # in SIDES order
    border_px: tuple[int, ...]  # mask pixels on each of those borders

    @property
    def reason(self) -> str:
        """For people: "cut by the top image border (44 mask px on it)"."""
        if len(self.sides) == 1:
            return f"cut by the {self.sides[0]} image border ({self.border_px[0]} mask px on it)"
        return (f"cut by the {' and '.join(self.sides)} image borders "
                f"({' and '.join(str(n) for n in self.border_px)} mask px on them)")


def view_cut(mask: np.ndarray, min_px: int) -> ViewCut | None:
    """The borders with at least ``min_px`` mask pixels on their outermost row or column; None when
    the cloth lies inside the view."""
    m = check_mask(mask, min_pixels=0)
    counts = {"top": int(m[0].sum()), "bottom": int(m[-1].sum()), "left": int(m[:, 0].sum()),
              "right": int(m[:, -1].sum())}
    sides = tuple(s for s in SIDES if counts[s] >= min_px)
    return ViewCut(sides, tuple(counts[s] for s in sides)) if sides else None


@dataclass(frozen=True)
class RecentreConfig:
    """How the trees bring a cloth cut by the image border back into view (``trees.recentre``)."""

    # Carries while the mask is still cut, refused plans included: one to bring the cloth back, and
    # room for a refused plan or a carry the trailing cloth did not follow far enough.
    max_recentres: int = 3
    # The carry along a cut axis, as fractions of the image's size along it: at least the minimum
    # (a cloth whose visible part is already centred still has to move), never closer than the
    # margin to the opposite border, at most the maximum (one arm's carry stays within its reach).
    min_shift_fraction: float = 0.1
    margin_fraction: float = 0.05
    max_shift_fraction: float = 0.35
    # ~6 mm on the overhead camera at 1.2 m: the fingers close on cloth, not on its edge or the table.
    pick_inset_px: float = 3.0
    # The picks come from this leading fraction of the visible cloth, along the carry.
    lead_band_fraction: float = 0.25
    # The two-arm candidate's picks: this far apart across the leading band, as a fraction of its
    # width (inset so each gripper still meets cloth).
    pair_spread_fraction: float = 0.8

    def __post_init__(self):
        if not isinstance(self.max_recentres, int) or isinstance(self.max_recentres, bool) or self.max_recentres < 1:
            raise ConfigError(f"RecentreConfig.max_recentres must be a positive integer, got {self.max_recentres!r}")
        for name in ("min_shift_fraction", "margin_fraction", "max_shift_fraction", "lead_band_fraction",
                     "pair_spread_fraction"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 1):
                raise ConfigError(f"RecentreConfig.{name} must be in [0, 1], got {v!r}")
        if not self.min_shift_fraction <= self.max_shift_fraction or self.max_shift_fraction == 0:
            raise ConfigError("RecentreConfig needs 0 < max_shift_fraction and "
                              "min_shift_fraction <= max_shift_fraction")
        if self.lead_band_fraction == 0:
            raise ConfigError("RecentreConfig.lead_band_fraction must be above 0")
        if not (isinstance(self.pick_inset_px, (int, float)) and math.isfinite(self.pick_inset_px)
                and self.pick_inset_px >= 0):
            raise ConfigError(f"RecentreConfig.pick_inset_px must be >= 0, got {self.pick_inset_px!r}")


@dataclass(frozen=True)
class RecentrePlan:
    """The carry (pixels) and its pick & place candidates, best first; ``reason`` says why there are none."""

    shift_px: tuple[float, float]
    candidates: tuple[GraspAction, ...]
    reason: str = ""


def recentre_shift_px(mask: np.ndarray, cut: ViewCut, config: RecentreConfig) -> tuple[tuple[float, float], str]:
    """The carry (du, dv) that brings the cut cloth toward the view centre, and why an axis could
    not move ("" when both could or had no need to)."""
    m = check_mask(mask)
    h, w = m.shape
    vs, us = np.nonzero(m)
    shift, blocked = [0.0, 0.0], []
    for axis, (low, high), size, coords in ((0, ("left", "right"), w, us), (1, ("top", "bottom"), h, vs)):
        lo_cut, hi_cut = low in cut.sides, high in cut.sides
        if lo_cut and hi_cut:
            blocked.append(f"the cloth spans the view from the {low} to the {high} border")
            continue
        if not (lo_cut or hi_cut):
            continue
        first, last = float(coords.min()), float(coords.max())
        toward = 1.0 if lo_cut else -1.0  # away from the cut border
        centring = toward * ((size - 1) / 2.0 - (first + last) / 2.0)
        margin = config.margin_fraction * size
        room = (size - 1 - margin - last) if toward > 0 else (first - margin)
        amount = min(max(centring, config.min_shift_fraction * size), room, config.max_shift_fraction * size)
        if amount < 1.0:
            side = high if lo_cut else low
            blocked.append(f"the cloth reaches within {max(room, 0.0) + margin:.0f} px of the {side} border "
                           f"opposite the cut: no room to carry it")
            continue
        shift[axis] = toward * amount
    return (shift[0], shift[1]), "; ".join(blocked)


def plan_recentre(mask: np.ndarray, cut: ViewCut, config: RecentreConfig | None = None) -> RecentrePlan:
    """Pick & place candidates that carry the visible cloth by ``recentre_shift_px``."""
    config = config or RecentreConfig()
    m = check_mask(mask)
    (du, dv), blocked = recentre_shift_px(m, cut, config)
    distance = math.hypot(du, dv)
    if distance == 0.0:
        return RecentrePlan((0.0, 0.0), (), blocked or "no cut border to carry the cloth away from")
    # Distance to the nearest non-cloth pixel, the image border counting as one: cloth beyond the
    # border is not seen, so it cannot be grasped.
    padded = np.pad(m.astype(np.uint8), 1)
    inside = cv2.distanceTransform(padded, cv2.DIST_L2, 5)[1:-1, 1:-1]
    graspable = inside >= max(config.pick_inset_px, 1.0)
    if not graspable.any():
        return RecentrePlan((du, dv), (), f"no graspable cloth in view: the visible cloth is at most "
                                          f"{float(inside.max()):.1f} px deep (RecentreConfig.pick_inset_px "
                                          f"{config.pick_inset_px})")
    vs, us = np.nonzero(graspable)
    points = np.stack([us, vs], axis=1).astype(float)
    d = np.array([du, dv]) / distance
    across = np.array([-d[1], d[0]])
    lead = points @ d
    band = points[lead >= np.quantile(lead, 1.0 - config.lead_band_fraction)]
    q = band @ across
    angle = math.atan2(dv, du)

    def nearest(at: float) -> tuple[float, float]:
        # the band pixel closest across to ``at``, the most leading one among equals
        i = int(np.lexsort((-(band @ d), np.abs(q - at)))[0])
        return float(band[i, 0]), float(band[i, 1])

    lo, hi, mid = float(q.min()), float(q.max()), float(np.median(q))
    half = config.pair_spread_fraction * (hi - lo) / 2.0
    centre = (lo + hi) / 2.0
    actions, seen = [], set()

    def add(pick, value, pair=None):
        key = (pick, pair)
        if key in seen or (pair is not None and pair == pick):
            return
        seen.add(key)
        actions.append(GraspAction("pick_place", pick, angle, distance, value=value, source="recentre", pair_px=pair))

    if half > 0:
        add(nearest(centre - half), 1.0, pair=nearest(centre + half))
    for i, at in enumerate((mid, lo + 0.25 * (hi - lo), lo + 0.75 * (hi - lo), lo + 0.1 * (hi - lo),
                            lo + 0.9 * (hi - lo))):
        add(nearest(at), 0.9 - 0.1 * i)
    return RecentrePlan((du, dv), tuple(actions))


__all__ = ["SIDES", "RecentreConfig", "RecentrePlan", "ViewCut", "plan_recentre", "recentre_shift_px", "view_cut"]
