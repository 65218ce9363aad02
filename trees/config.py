"""Typed configuration of the trees: the paper's thresholds, the action bound, the fold geometry.

Defaults are the paper's (S1 = 0.65, S2 = 0.8, at most 20 actions) or the peer systems' published
heuristics (Cloth Funnels' T-shirt fold fractions, Canberk et al., ICRA 2023).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from kinematics.errors import ConfigError
from perception.grasping.folded_edge import FoldedEdgeConfig
from perception.grasping.recentre import RecentreConfig
from perception.grasping.restore import RestoreConfig
from perception.keypoints.base import KEYPOINT_NAMES
from trees.gate import FlatGateConfig
from trees.grasps import CandidateParamsConfig, LineFlingConfig
from trees.validity import ActionValidityConfig

FABRICS = tuple(KEYPOINT_NAMES)


def _fraction(name: str, value: float, low: float = 0.0, high: float = 1.0) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and low <= value <= high):
        raise ConfigError(f"{name} must be a number in [{low}, {high}], got {value!r}")


def check_fabric(fabric: str) -> str:
    if fabric not in KEYPOINT_NAMES:
        raise ConfigError(f"unknown fabric {fabric!r}; known fabrics: {', '.join(FABRICS)}")
    return fabric


# The paper's Table 1 baselines beside its multi-primitive policy: one primitive only, or the two
# quasi-static ones chosen by Eq. 4; each with the primitives it may execute (a fallback never
# leaves its policy's set).
POLICY_PRIMITIVES = {"multi": ("fling", "pick_place", "pick_drag"), "fling": ("fling",), "pp": ("pick_place",),
                     "pd": ("pick_drag",), "pp+pd": ("pick_place", "pick_drag")}
POLICY_MODES = tuple(POLICY_PRIMITIVES)


@dataclass(frozen=True)
class PrimitivePolicyConfig:
    """Eq. 3 thresholds: fling below ``s1``, fine-tuning above ``s2`` (also the unfold gate).
    ``mode`` "multi" is Eq. 3 + Eq. 4; the others are single-primitive or quasi-static baselines."""

    s1: float = 0.65
    s2: float = 0.8
    mode: str = "multi"
    # Eq. 4 drags when d_ss < drag_below_ratio * d0; 1.0 is the paper's rule as written. Ours: a
    # sleeve within 10 % of its flat length is not tucked: d_ss and d0 are both detector
    # measurements (crumpled T-shirt seed 1000: 14 drags in a row, 10 of them at 0.94-0.99 d0 on
    # a sleeve lying at full length, coverage 0.72 -> 0.73).
    drag_below_ratio: float = 0.9

    def __post_init__(self):
        if not (isinstance(self.drag_below_ratio, (int, float)) and 0 < self.drag_below_ratio <= 1):
            raise ConfigError(f"drag_below_ratio must be in (0, 1], got {self.drag_below_ratio!r}")
        if self.mode not in POLICY_MODES:
            raise ConfigError(f"unknown policy {self.mode!r}; known: {', '.join(POLICY_MODES)}")
        _fraction("S1", self.s1)
        _fraction("S2", self.s2)
        if not self.s1 < self.s2:
            raise ConfigError(f"S1 must be below S2, got S1={self.s1}, S2={self.s2}")


@dataclass(frozen=True)
class SameSidePair:
    """Eq. 4's K_ss / d_ss / d0 for one side: two keypoints of the same side and their distance on
    the table when the fabric lies fully unfolded (``flat_distance_m`` = d0)."""

    side: str
    first: str
    second: str
    flat_distance_m: float

    def __post_init__(self):
        if not (math.isfinite(self.flat_distance_m) and self.flat_distance_m > 0):
            raise ConfigError(f"d0 for the {self.side} side must be a positive distance in metres, "
                              f"got {self.flat_distance_m!r}")


def tshirt_same_side_pairs(left_d0_m: float, right_d0_m: float | None = None) -> tuple[SameSidePair, ...]:
    """Shoulder -> sleeve pairs of the long-sleeved T-shirt (the paper's example of Eq. 4)."""
    right = left_d0_m if right_d0_m is None else right_d0_m
    return (SameSidePair("left", "left_shoulder", "left_sleeve", left_d0_m),
            SameSidePair("right", "right_shoulder", "right_sleeve", right))


# sqrt(0.38^2 + 0.05^2): shoulder to cuff centre of sim.garments.TShirtSpec's default outline. The
# executive replaces it with the distance measured on a flat capture of the garment in use.
DEFAULT_TSHIRT_D0_M = 0.383


@dataclass(frozen=True)
class RepeatGuardConfig:
    """Grasp candidates like one of the last ``lookback`` executed actions of the same primitive that
    raised coverage by less than ``min_gain`` go to the back of the list (``trees.grasps``): on a
    towel folded in half the mask-extreme fling was drawn again and again (coverage stuck near 0.6
    for 14 actions)."""

    enabled: bool = True
    lookback: int = 3
    min_gain: float = 0.02
    same_centre_px: float = 30.0
    same_angle_rad: float = 0.26  # ~15 deg, line angles compared modulo pi

    def __post_init__(self):
        if not isinstance(self.lookback, int) or self.lookback < 1:
            raise ConfigError(f"RepeatGuardConfig.lookback must be a positive integer, got {self.lookback!r}")
        for n in ("same_centre_px", "same_angle_rad"):
            v = getattr(self, n)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"RepeatGuardConfig.{n} must be positive, got {v!r}")


@dataclass(frozen=True)
class StallEscapeConfig:
    """Our addition to Eq. 3 (``trees.policy.stalled``): when the last ``window`` executed unfold
    actions were all quasi-static and together raised coverage by less than ``min_gain``, the next
    action is a fling, for the fabrics named. With the 0.05 m pick & place a towel between S1 and
    S2 crept (seed 2001: 0.671 -> 0.751 in 13 pulls) because Eq. 3 draws a fling there with only
    P = S2 - C; the edge fling gained +0.11 on average from 0.5-0.65.
    Above S2 too (``below_s2_only`` False): a towel stalled there at 0.83-0.87 has an edge turned
    under that no pull undoes, and a fling by one edge's corners (the outline's where the detector
    misses them, ``GeometricGraspConfig.outline_corner_rectangularity``) lays it open again
    (development seed 2000: 0.832 -> 0.956, folded at action 9 after 17 stalled pulls without it;
    seed 2001 still stalled). Escapes above S2 lost coverage while they held the towel by its
    middle (0.849 -> 0.619, 0.878 -> 0.809)."""

    enabled: bool = True
    window: int = 3
    min_gain: float = 0.03
    fabrics: tuple[str, ...] = ("towel",)
    below_s2_only: bool = False

    def __post_init__(self):
        if not isinstance(self.window, int) or isinstance(self.window, bool) or self.window < 1:
            raise ConfigError(f"StallEscapeConfig.window must be a positive integer, got {self.window!r}")
        if not (isinstance(self.min_gain, (int, float)) and math.isfinite(self.min_gain)):
            raise ConfigError(f"StallEscapeConfig.min_gain must be a finite number, got {self.min_gain!r}")
        unknown = [f for f in self.fabrics if f not in KEYPOINT_NAMES]
        if unknown:
            raise ConfigError(f"StallEscapeConfig.fabrics names unknown fabrics {unknown}")


@dataclass(frozen=True)
class BodyInPlaceConfig:
    """Our addition to Eq. 3 (``trees.policy``): when the flat outline registered to the cloth
    overlaps it with IoU >= ``min_outline_iou`` and an uncovered part of it is at least
    ``min_part_area_m2`` (a sleeve or flap folded over, under or aside), the action is quasi-static
    whatever the draw. A fling cannot put a sleeve back on a shirt whose body already lies flat: it
    throws the body out of shape again, and below S1 Eq. 3 draws a fling with P = 0.99. Not after
    ``max_restores_in_row`` quasi-static actions in a row that together gained less than
    ``min_gain``, so a part the restores cannot move hands the choice back to Eq. 3."""

    # Off by default: on crumpled T-shirts (development seed 2000) the overrides' restores lost
    # 0.05-0.1 coverage per run of three; a body the outline registration calls "in place" at IoU
    # 0.55-0.65 is usually still folded.
    enabled: bool = False
    min_outline_iou: float = 0.55
    min_part_area_m2: float = 0.015
    min_coverage: float = 0.45
    max_restores_in_row: int = 3
    min_gain: float = 0.03

    def __post_init__(self):
        if not isinstance(self.max_restores_in_row, int) or self.max_restores_in_row < 1:
            raise ConfigError(f"BodyInPlaceConfig.max_restores_in_row must be a positive integer, "
                              f"got {self.max_restores_in_row!r}")
        _fraction("min_outline_iou", self.min_outline_iou)
        if not (isinstance(self.min_part_area_m2, (int, float)) and math.isfinite(self.min_part_area_m2)
                and self.min_part_area_m2 > 0):
            raise ConfigError(f"BodyInPlaceConfig.min_part_area_m2 must be positive, got {self.min_part_area_m2!r}")


@dataclass(frozen=True)
class UnfoldConfig:
    policy: PrimitivePolicyConfig = field(default_factory=PrimitivePolicyConfig)
    max_actions: int = 20  # the paper's failure bound, for the whole episode (unfold + fold)
    max_failures_in_row: int = 3
    grasp_candidates: int = 5  # how many best-first valid candidates an action may fall back through
    # The policy is asked for this many times grasp_candidates; the first valid ones are kept
    # (trees.validity): a mask-only policy proposes many the arms cannot execute.
    candidate_oversample: int = 4
    validity: ActionValidityConfig = field(default_factory=ActionValidityConfig)
    repeat_guard: RepeatGuardConfig = field(default_factory=RepeatGuardConfig)
    # Only in the "multi" policy: the baselines keep their fixed primitives.
    stall_escape: StallEscapeConfig = field(default_factory=StallEscapeConfig)
    # When the drawn primitive has no valid grasp (a pile too small for two grasps 0.17 m apart),
    # try these instead, in order, as far as the policy's own primitives allow (fallbacks_for):
    # "pp+pd" falls back from pick & drag to pick & place, the single-primitive baselines never.
    primitive_fallbacks: dict[str, tuple[str, ...]] = field(
        default_factory=lambda: {"fling": ("pick_place",), "pick_drag": ("pick_place",), "pick_place": ()})
    # Keypoints the gate needs detected; None = every keypoint of the fabric (the fold uses them all).
    required_keypoints: tuple[str, ...] | None = None
    # Eq. 4 pairs per fabric. The paper defines K_ss for the T-shirt's shoulder/sleeve; a towel has
    # no such pair, so its quasi-static choice is always pick & place ("others").
    same_side_pairs: dict[str, tuple[SameSidePair, ...]] = field(
        default_factory=lambda: {"tshirt": tshirt_same_side_pairs(DEFAULT_TSHIRT_D0_M), "towel": ()})
    # The gate's extra coverage bar per fabric (towel 0.9; trees.gate.PAPER_GATE is the paper's gate).
    flat_gate: FlatGateConfig = field(default_factory=FlatGateConfig)
    # How candidates become skill parameters (an unfold pick & place lifts 0.05 m, not 0.18 m).
    candidate_params: CandidateParamsConfig = field(default_factory=CandidateParamsConfig)
    # Quasi-static candidates that carry a misplaced part to its place on the registered flat
    # template (perception.grasping.restore); None: the outline policy's candidates alone.
    restore: RestoreConfig | None = field(default_factory=RestoreConfig)
    body_in_place: BodyInPlaceConfig = field(default_factory=BodyInPlaceConfig)
    # A towel open but for a strip folded back along one edge is flung by that edge or the one
    # opposite, not pulled (pulls slide both layers; perception.grasping.folded_edge). Only in "multi".
    folded_edge: FoldedEdgeConfig = field(default_factory=FoldedEdgeConfig)
    # Centre-line flings (no garment edge known) only below a coverage; above it such an action
    # becomes a pull (trees.grasps.LineFlingConfig). Only in "multi".
    line_fling: LineFlingConfig = field(default_factory=LineFlingConfig)
    # A cloth the image border cuts is carried back toward the view centre before the unfold goes
    # on (trees.recentre); None: the cut is recorded and nothing is done about it.
    recentre: RecentreConfig | None = field(default_factory=RecentreConfig)

    def __post_init__(self):
        for name in ("max_actions", "max_failures_in_row", "grasp_candidates", "candidate_oversample"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ConfigError(f"{name} must be a positive integer, got {v!r}")
        for k, v in self.primitive_fallbacks.items():
            bad = [p for p in (k, *v) if p not in ("fling", "pick_place", "pick_drag")]
            if bad:
                raise ConfigError(f"primitive_fallbacks names unknown primitives {bad}")
        unknown = set(self.same_side_pairs) - set(FABRICS)
        if unknown:
            raise ConfigError(f"same_side_pairs for unknown fabrics {sorted(unknown)}")
        for fabric, pairs in self.same_side_pairs.items():
            for p in pairs:
                for kp in (p.first, p.second):
                    if kp not in KEYPOINT_NAMES[fabric]:
                        raise ConfigError(f"{kp!r} is not a {fabric} keypoint; known: {KEYPOINT_NAMES[fabric]}")

    def keypoints_needed(self, fabric: str) -> tuple[str, ...]:
        check_fabric(fabric)
        if self.required_keypoints is None:
            return KEYPOINT_NAMES[fabric]
        unknown = [k for k in self.required_keypoints if k not in KEYPOINT_NAMES[fabric]]
        if unknown:
            raise ConfigError(f"required keypoints {unknown} are not {fabric} keypoints; "
                              f"known: {KEYPOINT_NAMES[fabric]}")
        return self.required_keypoints

    def pairs_for(self, fabric: str) -> tuple[SameSidePair, ...]:
        return self.same_side_pairs.get(check_fabric(fabric), ())

    def fallbacks_for(self, mode: str) -> dict[str, tuple[str, ...]]:
        """``primitive_fallbacks`` restricted to the primitives policy ``mode`` may execute."""
        if mode not in POLICY_PRIMITIVES:
            raise ConfigError(f"unknown policy {mode!r}; known: {', '.join(POLICY_MODES)}")
        allowed = POLICY_PRIMITIVES[mode]
        out = {k: tuple(p for p in v if p in allowed) for k, v in self.primitive_fallbacks.items() if k in allowed}
        return {k: v for k, v in out.items() if v}


@dataclass(frozen=True)
class TshirtFoldConfig:
    """Cloth Funnels' heuristic (Canberk et al., ICRA 2023), with the paper's order: left sleeve, right
    sleeve, then shoulders onto the waist."""

    # Each sleeve goes toward (hem_mix * hem midpoint + (1 - hem_mix) * same-side hem corner).
    hem_mix: float = 0.9
    shoulder_pick_fraction: float = 0.95  # pick at hem + f * (shoulder - hem)
    shoulder_place_fraction: float = 0.2  # place at hem + f * (shoulder - hem)
    # The sleeve's cuff is carried this high (m): at the unfold's 0.18 m the hanging sleeve dragged
    # its shoulder ~45 px (~9 cm) inward (fold_tshirt from flat, seed 0).
    sleeve_lift_m: float | None = 0.08
    # "fold": each sleeve goes over as a one-arm fold (the fold skill's arc; sleeve_lift_m unused);
    # "pick_place": carried straight at sleeve_lift_m (trees.fold_plans.tshirt_steps has the numbers).
    sleeve_skill: str = "fold"

    def __post_init__(self):
        for n in ("hem_mix", "shoulder_pick_fraction", "shoulder_place_fraction"):
            _fraction(n, getattr(self, n))
        if self.sleeve_lift_m is not None and not (math.isfinite(self.sleeve_lift_m) and self.sleeve_lift_m > 0):
            raise ConfigError(f"sleeve_lift_m must be positive (or None for the skill's own), got {self.sleeve_lift_m!r}")
        if self.sleeve_skill not in ("fold", "pick_place"):
            raise ConfigError(f"sleeve_skill must be 'fold' or 'pick_place', got {self.sleeve_skill!r}")
        if self.shoulder_place_fraction >= self.shoulder_pick_fraction:
            raise ConfigError("shoulder_place_fraction must be below shoulder_pick_fraction")


TOWEL_FOLD_ORIENTATIONS = ("across_arms", "longer_side")
TOWEL_FOLD_CARRIES = ("longer", "corners")


@dataclass(frozen=True)
class TowelFoldConfig:
    """Fold in half, then in half again; each fold carries one edge's two corners onto the opposite
    edge's corners.

    ``orientation`` picks which edge: ``"across_arms"`` carries the edge whose two corners lie
    farthest apart along the image's u axis (the axis between the two arm bases in this cell), so
    each arm picks on its own side and moves along v, which both arms reach; ``"longer_side"``
    halves the longer side first (the textbook fold, whose picks can land on one arm's side)."""

    # Fraction of the way from the picked corner to the opposite corner where it is placed; just
    # under 1 keeps the carried layer from hanging over the far edge.
    place_fraction: float = 0.95
    n_folds: int = 2
    orientation: str = "across_arms"
    # Where the folds after the first find the corners: "outline" (the folded rectangle's, from the
    # mask; trees.fold_plans.towel_outline_corners) or "keypoints" (the detector's, as the first).
    later_folds_from: str = "outline"
    # How the two picked corners travel (trees.fold_plans.towel_half): "longer" both by one vector
    # (the corner-to-corner vectors' mean direction, at the longer one's length), "corners" each
    # onto its own opposite corner. From 26 development states past the gate: folded 22 and 9
    # (docs/results/fold-carry).
    carry: str = "longer"

    def __post_init__(self):
        if self.orientation not in TOWEL_FOLD_ORIENTATIONS:
            raise ConfigError(f"towel fold orientation must be one of {TOWEL_FOLD_ORIENTATIONS}, "
                              f"got {self.orientation!r}")
        _fraction("place_fraction", self.place_fraction, 0.5, 1.0)
        if self.carry not in TOWEL_FOLD_CARRIES:
            raise ConfigError(f"towel fold carry must be one of {TOWEL_FOLD_CARRIES}, got {self.carry!r}")
        if self.later_folds_from not in ("outline", "keypoints"):
            raise ConfigError(f"later_folds_from must be 'outline' or 'keypoints', got {self.later_folds_from!r}")
        if not isinstance(self.n_folds, int) or self.n_folds < 1:
            raise ConfigError(f"n_folds must be a positive integer, got {self.n_folds!r}")


@dataclass(frozen=True)
class KeypointRecallConfig:
    """Between fold steps, a keypoint the detector no longer finds is taken from the previous
    observation when no fold since has picked within ``moved_radius_px`` of it and the cloth is
    still under it (``trees.recall``)."""

    enabled: bool = True
    moved_radius_px: float = 40.0  # ~7 cm on the table at the overhead camera's scale
    on_cloth_window_px: int = 4  # the mask must have cloth this close to a recalled keypoint ...
    # ... else it moves to the nearest cloth pixel this close (fold_tshirt from flat, seed 0: the two
    # sleeve folds pulled the shoulders ~45 px inward)
    snap_radius_px: float = 60.0
    # Towel corners still missing after that (two or more) come from the outline's rectangle, as
    # at the unfold gate (``FlatGateConfig.outline_rectangularity``); None: not from the outline.
    outline_rectangularity: float | None = 0.85
    outline_agree_px: float = 15.0

    def __post_init__(self):
        if not (isinstance(self.moved_radius_px, (int, float)) and math.isfinite(self.moved_radius_px)
                and self.moved_radius_px > 0):
            raise ConfigError(f"moved_radius_px must be positive, got {self.moved_radius_px!r}")
        if not (isinstance(self.snap_radius_px, (int, float)) and math.isfinite(self.snap_radius_px)
                and self.snap_radius_px >= self.on_cloth_window_px):
            raise ConfigError(f"snap_radius_px must be finite and >= on_cloth_window_px, got {self.snap_radius_px!r}")
        if not isinstance(self.on_cloth_window_px, int) or self.on_cloth_window_px < 0:
            raise ConfigError(f"on_cloth_window_px must be a non-negative integer, got {self.on_cloth_window_px!r}")


@dataclass(frozen=True)
class FoldPickConfig:
    """Fold steps' picks moved onto the cloth (``trees.fold_plans.picks_onto_cloth``): on a step's
    first try at least ``insets_px[0]`` inside the outline, on its k-th retry ``insets_px[k]`` (the
    last one for later retries). A towel corner picked 2 px off its thin tip closed on no cloth on
    all three tries of the same plan (docs/results/census-towel-crumpled)."""

    insets_px: tuple[float, ...] = (2.0, 6.0, 10.0)
    radius_px: float = 25.0  # a pick farther than this from deep enough cloth is left alone

    def __post_init__(self):
        if not self.insets_px or not all(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0
                                         for v in self.insets_px):
            raise ConfigError(f"FoldPickConfig.insets_px must be non-negative numbers, got {self.insets_px!r}")
        if not (isinstance(self.radius_px, (int, float)) and math.isfinite(self.radius_px) and self.radius_px > 0):
            raise ConfigError(f"FoldPickConfig.radius_px must be positive, got {self.radius_px!r}")


@dataclass(frozen=True)
class TreeConfig:
    seed: int = 0  # seeds the Eq. 3 draw (numpy Generator)
    unfold: UnfoldConfig = field(default_factory=UnfoldConfig)
    tshirt_fold: TshirtFoldConfig = field(default_factory=TshirtFoldConfig)
    towel_fold: TowelFoldConfig = field(default_factory=TowelFoldConfig)
    recall: KeypointRecallConfig = field(default_factory=KeypointRecallConfig)
    # None: fold steps pick exactly where their plan says
    fold_pick: FoldPickConfig | None = field(default_factory=FoldPickConfig)

    def __post_init__(self):
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ConfigError(f"seed must be a non-negative integer, got {self.seed!r}")
