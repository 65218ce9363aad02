"""The unfold gate: coverage above S2 and the needed keypoints detected (the paper's Fig. 4), and,
our addition, a higher coverage bar for fabrics the fold needs flatter (the towel, by default).
Above that bar a towel whose one undetected corner the mask shows where the other three put it
passes too: the fold step completes that corner the same way (``trees.recall``)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import py_trees
from py_trees.common import Access, Status

from kinematics.errors import ConfigError, FabricFoldError
from perception.grasping.geometric import MaskGeometry
from perception.grasping.towel_corners import complete_from_outline, drop_interior_corners
from perception.keypoints.base import KEYPOINT_NAMES, KeypointSet
from perception.keypoints.ordering import missing_towel_corner
from perception.grasping.folded_edge import FoldedEdgeConfig, FoldedEdgeDetector
from trees.keys import OBS_COUNT_KEY, OBS_COVERAGE_KEY, OBS_FRAME_KEY, OBS_KEYPOINTS_KEY, OBS_MASK_KEY, OBS_VIEW_CUT_KEY


@dataclass(frozen=True)
class FlatGateConfig:
    """Per fabric, the coverage the gate also needs (``coverage >= min_coverage``) on top of the
    paper's ``coverage > S2``. An empty mapping is the paper's gate.

    The towel's 0.9: folds from a flat towel pass the judge 6/6, but every crumpled towel that
    left the unfold below it failed: at 0.817/0.801 (seeds 1003/1004, S2 = 0.8),
    0.855/0.857 (dev seeds 2003/2005 with a 0.85 bar, an edge still turned under: 3.1/4.3 cm mean
    node distance against the judge's 3 cm)."""

    min_coverage: dict[str, float] = field(default_factory=lambda: {"towel": 0.9})
    # Above the bar, a towel's one undetected corner counts when the cloth reaches to within
    # corner_tolerance_px of where the other three put it, measured along the ray from the mask
    # centre (a corner turned under ends the cloth at the fold, short of it). The detector missed
    # a corner of towels lying at 0.862 and 0.961 (seeds 1005, 1002); each then
    # spent its remaining actions on pulls.
    infer_towel_corner: bool = True
    corner_tolerance_px: float = 10.0
    # Above the bar, a towel corner detected deeper than this inside the cloth does not count (the
    # detector marks the fold of a corner turned under: dev seed 2004 passed at 0.927 with corner4
    # ~29 px inside and its fold failed the judge). None: corners as detected.
    corner_max_inside_px: float | None = 12.0
    # Above the bar, towel corners the detector missed (two or more) are taken from the outline's
    # minimum-area rectangle when the mask fills at least outline_rectangularity of it and the
    # detected corners lie within outline_agree_px of it (``towel_corners.complete_from_outline``):
    # the detector can miss two corners of an open towel. None: not from the outline.
    outline_rectangularity: float | None = 0.85
    outline_agree_px: float = 15.0

    def __post_init__(self):
        unknown = set(self.min_coverage) - set(KEYPOINT_NAMES)
        if unknown:
            raise ConfigError(f"FlatGateConfig.min_coverage names unknown fabrics {sorted(unknown)}; "
                              f"known: {', '.join(KEYPOINT_NAMES)}")
        for fabric, v in self.min_coverage.items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 1):
                raise ConfigError(f"FlatGateConfig.min_coverage[{fabric!r}] must be in [0, 1], got {v!r}")
        for name in ("corner_tolerance_px", "corner_max_inside_px", "outline_rectangularity", "outline_agree_px"):
            v = getattr(self, name)
            if name in ("corner_max_inside_px", "outline_rectangularity") and v is None:
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"FlatGateConfig.{name} must be a number >= 0, got {v!r}")

    def bar_for(self, fabric: str | None) -> float | None:
        return self.min_coverage.get(fabric) if fabric is not None else None


PAPER_GATE = FlatGateConfig(min_coverage={})


def cloth_reaches_missing_corner(keypoints: KeypointSet, mask: np.ndarray, tolerance_px: float) -> str | None:
    """The towel corner the detector missed (exactly one) when the mask reaches the parallelogram's
    place for it: the farthest cloth pixel on the ray from the mask centre through that place
    lies no more than ``tolerance_px`` short of it. None otherwise."""
    lost = missing_towel_corner(keypoints)
    if lost is None or mask is None or not np.asarray(mask).any():
        return None
    name, target = lost
    geo = MaskGeometry(np.asarray(mask, dtype=bool))
    d = target - geo.centroid
    dist = float(np.linalg.norm(d))
    if dist < 1e-6:
        return None
    far = geo.ray_extreme(geo.centroid, d / dist, 0.0)
    if far is None:
        return None
    return name if float(np.linalg.norm(far - geo.centroid)) >= dist - tolerance_px else None


def is_unfolded(coverage: float, detected: tuple[str, ...], s2: float, needed: tuple[str, ...],
                min_coverage: float | None = None) -> bool:
    return (coverage > s2 and (min_coverage is None or coverage >= min_coverage)
            and all(k in detected for k in needed))


class Unfolded(py_trees.behaviour.Behaviour):
    """``in_view_required``: shut while the latest observation's mask is cut by the image border
    (``/observation/view_cut``). The coverage and keypoints of a cloth partly out of view are not
    the cloth's, and the gate is re-checked every tick, so an open gate would halt the recentre
    that is bringing the cloth back (``trees.recentre``).

    ``folded_edge``: a towel past the bar whose outline shows a strip folded back along an edge
    (``perception.grasping.folded_edge``, with the flat capture from ``setup``) keeps the gate shut
    for at most ``gate_holds`` observations per episode, so the unfold's folded-edge fling can open
    it first; folded with the strip, the layers do not match."""

    def __init__(self, name: str, s2: float, needed: tuple[str, ...], flat: FlatGateConfig | None = None,
                 in_view_required: bool = False, folded_edge: FoldedEdgeConfig | None = None):
        super().__init__(name=name)
        self.s2 = s2
        self.needed = tuple(needed)
        self.flat = flat or FlatGateConfig()
        self.in_view_required = in_view_required
        self.folded_edge_config = folded_edge
        self.folded_edge: FoldedEdgeDetector | None = None
        self._held: set[int] = set()  # the observations the gate was held shut on for a strip
        self._strip_verdict: tuple[int, bool] | None = None  # (observation, strip seen) of the last check
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(OBS_FRAME_KEY, access=Access.READ)
        self.bb.register_key(OBS_COUNT_KEY, access=Access.READ)
        self.bb.register_key(OBS_COVERAGE_KEY, access=Access.READ)
        self.bb.register_key(OBS_KEYPOINTS_KEY, access=Access.READ)
        self.bb.register_key(OBS_MASK_KEY, access=Access.READ)
        self.bb.register_key(OBS_VIEW_CUT_KEY, access=Access.READ)

    def update(self) -> Status:
        if not (self.bb.exists(OBS_COVERAGE_KEY) and self.bb.exists(OBS_KEYPOINTS_KEY)):
            self.feedback_message = "no observation yet"
            return Status.FAILURE
        cut = self.bb.get(OBS_VIEW_CUT_KEY) if self.bb.exists(OBS_VIEW_CUT_KEY) else None
        if self.in_view_required and cut is not None:
            self.feedback_message = f"cloth out of view: {cut.reason}"
            return Status.FAILURE
        coverage = self.bb.get(OBS_COVERAGE_KEY)
        keypoints = self.bb.get(OBS_KEYPOINTS_KEY)
        bar = self.flat.bar_for(getattr(keypoints, "fabric", None))
        if bar is not None and self.flat.corner_max_inside_px is not None and self.bb.exists(OBS_MASK_KEY):
            keypoints = drop_interior_corners(keypoints, self.bb.get(OBS_MASK_KEY), self.flat.corner_max_inside_px)
        outlined = ()
        if (bar is not None and coverage >= bar and self.flat.outline_rectangularity is not None
                and self.bb.exists(OBS_MASK_KEY)):
            keypoints, outlined = complete_from_outline(keypoints, self.bb.get(OBS_MASK_KEY),
                                                        self.flat.outline_rectangularity, self.flat.outline_agree_px)
        detected = keypoints.detected
        missing = [k for k in self.needed if k not in detected]
        inferred = self._inferred(keypoints, coverage, bar) if len(missing) == 1 else None
        if inferred is not None and inferred == missing[0]:
            detected = detected + (inferred,)
        self.feedback_message = f"coverage {coverage:.3f} vs S2 {self.s2}" + (
            f" and flat bar {bar}" if bar is not None else "") + (
            f", missing {', '.join(missing)}" if missing else "") + (
            f" ({inferred} reached by the cloth)" if inferred in missing else "") + (
            f", {', '.join(outlined)} from the outline" if outlined else "")
        if not is_unfolded(coverage, detected, self.s2, self.needed, bar):
            return Status.FAILURE
        if self._strip_holds():
            self.feedback_message += ", shut: an edge lies folded back"
            return Status.FAILURE
        return Status.SUCCESS

    def setup(self, **kwargs) -> None:
        template = kwargs.get("flat_template")
        cfg = self.folded_edge_config
        if cfg is not None and cfg.gate_holds > 0 and template is not None:
            self.folded_edge = FoldedEdgeDetector(template, cfg)
        self._held, self._strip_verdict = set(), None

    def _strip_holds(self) -> bool:
        """Whether a strip folded back keeps the gate shut on this observation (diagnosed once per
        observation: the gate is ticked every tick)."""
        if self.folded_edge is None or not all(self.bb.exists(k) for k in (OBS_FRAME_KEY, OBS_MASK_KEY, OBS_COUNT_KEY)):
            return False
        count = self.bb.get(OBS_COUNT_KEY)
        if self._strip_verdict is not None and self._strip_verdict[0] == count:
            return self._strip_verdict[1]
        hold = (len(self._held) < self.folded_edge.config.gate_holds
                and self.folded_edge.diagnose(self.bb.get(OBS_FRAME_KEY), self.bb.get(OBS_MASK_KEY)) is not None)
        if hold:
            self._held.add(count)
        self._strip_verdict = (count, hold)
        return hold

    def _inferred(self, keypoints, coverage: float, bar: float | None) -> str | None:
        if not (self.flat.infer_towel_corner and bar is not None and coverage >= bar and coverage > self.s2
                and self.bb.exists(OBS_MASK_KEY)):
            return None
        try:
            return cloth_reaches_missing_corner(keypoints, self.bb.get(OBS_MASK_KEY), self.flat.corner_tolerance_px)
        except FabricFoldError:
            return None
