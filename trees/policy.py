"""The paper's primitive policy: Eq. 3 (dynamic vs quasi-static by coverage) and Eq. 4 (pick & drag
vs pick & place from same-side keypoints), as pure functions and one py_trees leaf.

Eq. 3, with C the coverage and a_d = fling, a_qs = quasi-static::

    P(fling) = 0.99            if C <= S1
               S2 - C          if S1 < C < S2
               0.01            if S2 <= C

Eq. 4: a_qs = pick & drag if K_ss and d_ss < d0, else pick & place. K_ss: both keypoints of a
same-side pair are detected; d_ss their distance; d0 the same distance on the flat fabric.
Distances are measured on the table plane (metres) so they do not depend on the camera height.
Ours: "d_ss < d0" is read with a tolerance, d_ss < ``drag_below_ratio`` * d0 (0.9 by default,
1.0 the paper's rule as written), because both distances are measured by the detector.

Our addition (``StallEscapeConfig``, on by default for the towel): after ``window`` quasi-static
actions in a row that together gained less than ``min_gain``, the next action is a fling (while
coverage is below S2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import py_trees
from py_trees.common import Access, Status

from kinematics.camera import PinholeCamera
from kinematics.errors import FabricFoldError, PerceptionError
from perception.keypoints.base import KeypointSet
from perception.grasping.folded_edge import FoldedEdgeConfig, FoldedEdgeDetector
from perception.grasping.restore import RestoreConfig, RestorePlanner
from perception.registration import misplacements
from trees.grasps import restore_cooling
from trees.config import BodyInPlaceConfig, PrimitivePolicyConfig, SameSidePair, StallEscapeConfig
from trees.keys import (ACTION_LOG_KEY, FAILURE_REASON_KEY, OBS_COVERAGE_KEY, OBS_FRAME_KEY, OBS_KEYPOINTS_KEY,
                        OBS_MASK_KEY, PRIMITIVE_KEY)

DYNAMIC = "fling"
QUASI_STATIC = "quasi_static"


def _check_coverage(coverage: float) -> float:
    c = float(coverage)
    if not math.isfinite(c) or c < 0:
        raise PerceptionError(f"coverage must be a finite non-negative number, got {coverage!r}")
    return c


def fling_probability(coverage: float, config: PrimitivePolicyConfig) -> float:
    """P(a_d | C) of Eq. 3, exactly as written (note the jump from 0.99 to S2 - S1 just above S1)."""
    c = _check_coverage(coverage)
    if c <= config.s1:
        return 0.99
    if c < config.s2:
        return config.s2 - c
    return 0.01


def draw_primitive_class(coverage: float, rng: np.random.Generator, config: PrimitivePolicyConfig) -> str:
    """One Eq. 3 draw: ``"fling"`` or ``"quasi_static"``."""
    return DYNAMIC if rng.random() < fling_probability(coverage, config) else QUASI_STATIC


@dataclass(frozen=True)
class SameSideMeasure:
    side: str
    distance_m: float  # d_ss
    flat_distance_m: float  # d0

    @property
    def ratio(self) -> float:
        return self.distance_m / self.flat_distance_m


def same_side_measures(keypoints: KeypointSet, camera: PinholeCamera,
                       pairs: tuple[SameSidePair, ...], table_z_m: float = 0.0) -> tuple[SameSideMeasure, ...]:
    """d_ss for every pair whose two keypoints are both detected (the pairs where K_ss holds)."""
    out = []
    for pair in pairs:
        a, b = keypoints.uv(pair.first), keypoints.uv(pair.second)
        if a is None or b is None:
            continue
        pa, pb = camera.pixel_ray_to_plane(np.stack([a, b]), table_z_m)[:, :2]
        out.append(SameSideMeasure(pair.side, float(np.linalg.norm(pa - pb)), pair.flat_distance_m))
    return tuple(out)


def quasi_static_primitive(measures: tuple[SameSideMeasure, ...],
                           below_ratio: float = 1.0) -> tuple[str, SameSideMeasure | None]:
    """Eq. 4 (shortened: d_ss < ``below_ratio`` * d0). Returns the primitive and, for pick & drag,
    the side to drag (the one whose keypoints are closest relative to d0, i.e. the most hidden or
    tucked sleeve)."""
    shortened = [m for m in measures if m.ratio < below_ratio]
    if not shortened:
        return "pick_place", None
    return "pick_drag", min(shortened, key=lambda m: m.ratio)


@dataclass(frozen=True)
class PrimitiveChoice:
    """One decision of the policy, with what it was based on (for the trace and the report)."""

    primitive: str  # "fling", "pick_place" or "pick_drag"
    coverage: float
    fling_probability: float
    drag_side: str | None = None
    same_side: tuple[SameSideMeasure, ...] = ()
    # set when the chosen primitive had no valid grasp and this one was used instead
    fallback_from: str | None = None
    # with fallback_from "fling": its only candidates were centre-line flings, withheld at this
    # coverage (trees.grasps.LineFlingConfig)
    line_fling_withheld: bool = False
    # a fling chosen because the quasi-static actions stalled (StallEscapeConfig), not drawn
    stall_escape: bool = False
    # quasi-static although Eq. 3 drew a fling: the body lies on its registered place and a part
    # does not (BodyInPlaceConfig)
    body_in_place: bool = False
    # pick & drag although Eq. 4 said pick & place: the part to restore lies over or under the body,
    # so the other arm pins the body while it is pulled out (perception.grasping.restore)
    restore_drag: bool = False
    # a fling although Eq. 3 / Eq. 4 said quasi-static: the towel lies open but for a strip folded
    # back along an edge, which pulls do not unfold (perception.grasping.folded_edge)
    folded_edge: bool = False


def choose_primitive(coverage: float, keypoints: KeypointSet | None, camera: PinholeCamera | None,
                     pairs: tuple[SameSidePair, ...], rng: np.random.Generator,
                     config: PrimitivePolicyConfig) -> PrimitiveChoice:
    """Eq. 3, then Eq. 4 when the draw is quasi-static (``config.mode`` "multi"); the baseline
    modes skip the draw: always fling, always pick & place, always pick & drag, or Eq. 4 alone."""
    fixed = {"fling": DYNAMIC, "pp": "pick_place", "pd": "pick_drag"}
    if config.mode in fixed:
        _check_coverage(coverage)
        primitive = fixed[config.mode]
        return PrimitiveChoice(primitive, float(coverage), 1.0 if primitive == DYNAMIC else 0.0)
    if config.mode == "pp+pd":
        p = 0.0
    else:
        p = fling_probability(coverage, config)
        if draw_primitive_class(coverage, rng, config) == DYNAMIC:
            return PrimitiveChoice(DYNAMIC, float(coverage), p)
    measures = ()
    if keypoints is not None and pairs:
        if camera is None:
            raise PerceptionError("Eq. 4 needs the camera to measure keypoint distances on the table")
        measures = same_side_measures(keypoints, camera, pairs)
    primitive, side = quasi_static_primitive(measures, config.drag_below_ratio)
    return PrimitiveChoice(primitive, float(coverage), p, None if side is None else side.side, measures)


def stalled(log, coverage_now: float, config: StallEscapeConfig) -> bool:
    """Whether the last ``config.window`` executed unfold actions were all quasi-static and raised
    coverage (from the first one's start to ``coverage_now``) by less than ``config.min_gain``."""
    runs = [r for r in log if r.executed and r.phase == "unfold" and r.coverage_before is not None]
    if len(runs) < config.window:
        return False
    last = runs[-config.window:]
    if any(r.primitive == DYNAMIC for r in last):
        return False
    return float(coverage_now) - last[0].coverage_before < config.min_gain


class ChoosePrimitive(py_trees.behaviour.Behaviour):
    """Reads the observation, draws the primitive (Eq. 3/Eq. 4) and writes a PrimitiveChoice."""

    def __init__(self, name: str, pairs: tuple[SameSidePair, ...], rng: np.random.Generator,
                 config: PrimitivePolicyConfig, stall_escape: StallEscapeConfig | None = None,
                 body_in_place: BodyInPlaceConfig | None = None, restore: RestoreConfig | None = None,
                 folded_edge: FoldedEdgeConfig | None = None):
        super().__init__(name=name)
        self.pairs = pairs
        self.folded_edge_config = folded_edge
        self.folded_edge: FoldedEdgeDetector | None = None
        self.rng = rng
        self.config = config
        self.stall_escape = stall_escape or StallEscapeConfig(enabled=False)
        self.body_in_place = body_in_place or BodyInPlaceConfig(enabled=False)
        self.restore_config = restore
        self.restore: RestorePlanner | None = None
        self.bb = self.attach_blackboard_client(name=name)
        for key in (OBS_COVERAGE_KEY, OBS_KEYPOINTS_KEY, OBS_FRAME_KEY, OBS_MASK_KEY, ACTION_LOG_KEY):
            self.bb.register_key(key, access=Access.READ)
        self.bb.register_key(PRIMITIVE_KEY, access=Access.WRITE)
        self.bb.register_key(FAILURE_REASON_KEY, access=Access.WRITE)

    def setup(self, **kwargs) -> None:
        template = kwargs.get("flat_template")
        if self.restore_config is not None and template is not None:
            self.restore = RestorePlanner(template, self.restore_config)
        if self.folded_edge_config is not None and template is not None:
            self.folded_edge = FoldedEdgeDetector(template, self.folded_edge_config)

    def update(self) -> Status:
        try:
            frame = self.bb.get(OBS_FRAME_KEY)
            coverage, keypoints = self.bb.get(OBS_COVERAGE_KEY), self.bb.get(OBS_KEYPOINTS_KEY)
            choice = choose_primitive(coverage, keypoints, frame.camera, self.pairs, self.rng, self.config)
            if choice.primitive != DYNAMIC and self._folded_edge(frame):
                choice = PrimitiveChoice(DYNAMIC, choice.coverage, choice.fling_probability, folded_edge=True)
            elif choice.primitive != DYNAMIC and self._stalled(coverage, keypoints):
                choice = PrimitiveChoice(DYNAMIC, choice.coverage, choice.fling_probability, stall_escape=True)
            elif choice.primitive == DYNAMIC and self._body_in_place(frame, coverage, keypoints):
                measures = same_side_measures(keypoints, frame.camera, self.pairs) if self.pairs else ()
                primitive, side = quasi_static_primitive(measures, self.config.drag_below_ratio)
                choice = PrimitiveChoice(primitive, choice.coverage, choice.fling_probability,
                                         None if side is None else side.side, measures, body_in_place=True)
            if choice.primitive == "pick_place" and self._flap_first(frame, keypoints):
                choice = replace(choice, primitive="pick_drag", restore_drag=True)
        except (FabricFoldError, KeyError) as e:
            reason = f"{self.name}: {e}"
            self.bb.set(FAILURE_REASON_KEY, reason)
            self.feedback_message = reason
            return Status.FAILURE
        self.bb.set(PRIMITIVE_KEY, choice)
        self.feedback_message = f"{choice.primitive} (P(fling)={choice.fling_probability:.2f})" + (
            ", quasi-static actions stalled" if choice.stall_escape else "") + (
            ", body in place, a part is not" if choice.body_in_place else "") + (
            ", dragged: the part lies over or under the body" if choice.restore_drag else "") + (
            ", an edge lies folded back" if choice.folded_edge else "")
        return Status.SUCCESS

    def _cooling(self) -> bool:
        log = self.bb.get(ACTION_LOG_KEY) if self.bb.exists(ACTION_LOG_KEY) else ()
        coverage = self.bb.get(OBS_COVERAGE_KEY) if self.bb.exists(OBS_COVERAGE_KEY) else None
        return restore_cooling(log, coverage, self.restore_config)

    def _flap_first(self, frame, keypoints) -> bool:
        """Whether the restore's best part lies over, under or bunched against other cloth: pulled
        alone, it drags the body after it (a shirt slid 0.1 m with its rolled shoulders)."""
        if (self.restore is None or self.config.mode != "multi" or not self.bb.exists(OBS_MASK_KEY)
                or self._cooling()):
            return False
        targets = self.restore.targets(frame, self.bb.get(OBS_MASK_KEY), keypoints)
        return bool(targets) and targets[0].kind in ("flap", "bunched")

    def _body_in_place(self, frame, coverage: float, keypoints) -> bool:
        cfg = self.body_in_place
        if (not cfg.enabled or self.restore is None or self.config.mode != "multi" or coverage < cfg.min_coverage
                or not self.bb.exists(OBS_MASK_KEY) or self._cooling()):
            return False
        log = self.bb.get(ACTION_LOG_KEY) if self.bb.exists(ACTION_LOG_KEY) else ()
        if stalled(log, coverage, StallEscapeConfig(window=cfg.max_restores_in_row, min_gain=cfg.min_gain)):
            return False
        if self.restore.template.fabric not in self.restore.config.fabrics:
            return False
        reg = self.restore.outline(frame, self.bb.get(OBS_MASK_KEY))
        if reg is None or reg.iou < cfg.min_outline_iou:
            return False
        return any(m.area_m2 >= cfg.min_part_area_m2 for m in misplacements(reg, self.restore.config.min_part_area_m2))

    def _folded_edge(self, frame) -> bool:
        if self.folded_edge is None or self.config.mode != "multi" or not self.bb.exists(OBS_MASK_KEY):
            return False
        log = self.bb.get(ACTION_LOG_KEY) if self.bb.exists(ACTION_LOG_KEY) else ()
        runs = [r for r in log if r.executed and r.phase == "unfold"]
        n = self.folded_edge.config.max_flings_in_row
        if len(runs) >= n and all(r.primitive == DYNAMIC for r in runs[-n:]):
            return False  # both edges flung and still folded: Eq. 3 chooses again
        return self.folded_edge.diagnose(frame, self.bb.get(OBS_MASK_KEY)) is not None

    def _stalled(self, coverage: float, keypoints) -> bool:
        cfg = self.stall_escape
        if not cfg.enabled or self.config.mode != "multi" or getattr(keypoints, "fabric", None) not in cfg.fabrics:
            return False
        if cfg.below_s2_only and coverage >= self.config.s2:
            return False
        log = self.bb.get(ACTION_LOG_KEY) if self.bb.exists(ACTION_LOG_KEY) else ()
        return stalled(log, coverage, cfg)
