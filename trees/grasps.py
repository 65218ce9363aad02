"""Grasp choice for the unfold loop: ask the injected GraspPolicy for best-first candidates of the
chosen primitive, turn a candidate into the skill's parameters, fall back to the next-best one."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import py_trees
from py_trees.common import Access, Status

from kinematics.errors import ConfigError, FabricFoldError
from perception.grasping.base import GraspAction, GraspPolicy, is_centre_line_fling
from perception.grasping.folded_edge import FoldedEdgeConfig, FoldedEdgeDetector
from perception.grasping.restore import RestoreConfig, RestorePlanner
from skills.params import LineGraspParams, PickPlaceParams
from trees.episode import AttemptSpec
from trees.validity import ActionValidity, ActionValidityConfig, filter_valid
from trees.keys import (ACTION_LOG_KEY, ATTEMPT_KEY, CANDIDATE_INDEX_KEY, CANDIDATES_KEY, FAILURE_REASON_KEY,
                        FALLBACK_KEY, INVALID_KEY, OBS_COVERAGE_KEY, OBS_FRAME_KEY, OBS_KEYPOINTS_KEY, OBS_MASK_KEY, PARAMS_KEYS, PRIMITIVE_KEY, REFUSED_KEY,
                        SKIPPED_KEY)


class GraspConversionError(FabricFoldError, ValueError):
    """A grasp candidate cannot be expressed as its skill's parameters."""


@dataclass(frozen=True)
class CandidateParamsConfig:
    """How the unfold loop turns a grasp candidate into skill parameters.

    ``pick_place_lift_m``: an unfold pick & place carries its point this high above the place
    height (None: the skill's own 0.18 m). Lifted 0.18 m, the pulled part of a towel hangs, drags
    the rest and lands with its corner turned under. The geometric policy's best pull on mild towel
    seeds 0-13 (``python -m benchmarks.grasp_policy --pp-lift --init mild --seeds 14 --keypoint-weights
    perception/weights/keypoints_unet.pt``): missing-corner pulls -0.131 mean (9 seeds, -0.291 ..
    +0.018) at 0.18 m, +0.015 (-0.040 .. +0.057) at 0.05 m; outward pulls -0.083 (5 seeds) at
    0.18 m, -0.002 at 0.05 m."""

    pick_place_lift_m: float | None = 0.05

    def __post_init__(self):
        v = self.pick_place_lift_m
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ConfigError(f"pick_place_lift_m must be positive (or None for the skill's own), got {v!r}")


@dataclass(frozen=True)
class LineFlingConfig:
    """Centre-line flings (``perception.grasping.base.is_centre_line_fling``: held at the mask's
    extremes on a line through its centre, no garment edge known) only below ``max_coverage``, for
    the fabrics named. Above it an action whose fling candidates are all centre lines falls back
    to the quasi-static primitive (``UnfoldConfig.primitive_fallbacks``), as if no fling were valid.
    A towel held by two points of its outline instead of one edge's ends lands folded; from an
    open towel that loses more than a pull gains (docs/results/line-fling). None: at any coverage."""

    max_coverage: float | None = 0.6
    fabrics: tuple[str, ...] = ("towel",)

    def __post_init__(self):
        v = self.max_coverage
        if v is not None and not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                                  and v >= 0):
            raise ConfigError(f"LineFlingConfig.max_coverage must be a number >= 0 or None, got {v!r}")
        if not isinstance(self.fabrics, tuple) or not all(isinstance(f, str) for f in self.fabrics):
            raise ConfigError(f"LineFlingConfig.fabrics must be a tuple of fabric names, got {self.fabrics!r}")

    def withholds(self, fabric: str | None, coverage: float | None) -> bool:
        """Whether centre-line flings are withheld from ``fabric`` at ``coverage``."""
        return (self.max_coverage is not None and fabric in self.fabrics and coverage is not None
                and float(coverage) >= self.max_coverage)


def to_skill_params(action: GraspAction, config: CandidateParamsConfig | None = None):
    """GraspAction (C, theta, omega, phi) -> the skills.params type of its primitive; ``config``
    None keeps the skill's own settings (data collection and the skill benchmarks)."""
    center = (float(action.center_px[0]), float(action.center_px[1]))
    if action.primitive in ("fling", "pick_drag"):
        return LineGraspParams(center_px=center, angle_rad=float(action.angle_rad),
                               width_px=None if action.width_px is None else float(action.width_px),
                               wrist_rad=float(action.wrist_rad),
                               drag_to_px=None if action.target_px is None else
                               (float(action.target_px[0]), float(action.target_px[1])))
    if action.width_px is None or not math.isfinite(action.width_px):
        raise GraspConversionError(f"pick_place candidate at {center} has no place distance (width_px)")
    place = (center[0] + action.width_px * math.cos(action.angle_rad),
             center[1] + action.width_px * math.sin(action.angle_rad))
    lift = action.lift_m if action.lift_m is not None else (None if config is None else config.pick_place_lift_m)
    pick2 = place2 = None
    if action.pair_px is not None:  # the other arm's pick, carried by the same offset
        pick2 = (float(action.pair_px[0]), float(action.pair_px[1]))
        place2 = (pick2[0] + place[0] - center[0], pick2[1] + place[1] - center[1])
    return PickPlaceParams(pick_px=center, place_px=place, wrist_rad=float(action.wrist_rad), lift_m=lift,
                           pick2_px=pick2, place2_px=place2)


def _grasp_key(params):
    """Parameters compared for "the same grasp": a pick & place's lift does not make it another."""
    return replace(params, lift_m=None) if isinstance(params, PickPlaceParams) else params


def _same_grasp(params, other, cfg) -> bool:
    """Whether two skill parameter sets grasp the cloth in (nearly) the same place."""
    if isinstance(params, LineGraspParams) and isinstance(other, LineGraspParams):
        d = math.dist(params.center_px, other.center_px)
        a = abs((params.angle_rad - other.angle_rad + math.pi / 2) % math.pi - math.pi / 2)
        return d < cfg.same_centre_px and a < cfg.same_angle_rad
    if isinstance(params, PickPlaceParams) and isinstance(other, PickPlaceParams):
        if params.pick2_px is not None and other.pick2_px is not None:
            # Two-arm pulls: the same way is the same pull wherever the cloth now lies, since an edge
            # pulled without gain has slid the cloth along (the next pull of it starts further out).
            turn = (_pull_angle(params) - _pull_angle(other) + math.pi) % (2 * math.pi) - math.pi
            return abs(turn) < cfg.same_angle_rad
        return math.dist(params.pick_px, other.pick_px) < cfg.same_centre_px
    return False


def _pull_angle(params: PickPlaceParams) -> float:
    return math.atan2(params.place_px[1] - params.pick_px[1], params.place_px[0] - params.pick_px[0])


def unproductive_params(log, coverage_now: float | None, primitive: str, cfg) -> list:
    """Parameters of those of the last ``cfg.lookback`` executed unfold actions that used
    ``primitive`` and raised coverage by less than ``cfg.min_gain`` (each judged by the next
    action's starting coverage, the latest by ``coverage_now``)."""
    runs = [r for r in log if r.executed and r.phase == "unfold" and r.coverage_before is not None]
    out = []
    for i in range(max(0, len(runs) - cfg.lookback), len(runs)):
        r = runs[i]
        after = runs[i + 1].coverage_before if i + 1 < len(runs) else coverage_now
        if r.primitive == primitive and after is not None and after - r.coverage_before < cfg.min_gain:
            out.append(r.params)
    return out


def restore_cooling(log, coverage_now: float | None, config: RestoreConfig | None) -> bool:
    """Whether a restore action lost more than ``config.max_loss`` coverage within the last
    ``config.cooldown_actions`` executed unfold actions (each judged by the next one's starting
    coverage, the latest by ``coverage_now``): then the restore sits out, and Eq. 3 / Eq. 4 and the
    grasp policy act alone."""
    if config is None:
        return False
    runs = [r for r in log if r.executed and r.phase == "unfold" and r.coverage_before is not None]
    for i in range(max(0, len(runs) - config.cooldown_actions), len(runs)):
        r = runs[i]
        after = runs[i + 1].coverage_before if i + 1 < len(runs) else coverage_now
        if r.source == "restore" and after is not None and r.coverage_before - after > config.max_loss:
            return True
    return False


def _params_or_none(action: GraspAction):
    try:
        return _grasp_key(to_skill_params(action))
    except FabricFoldError:
        return None


class ChooseGrasps(py_trees.behaviour.Behaviour):
    """Writes the policy's candidates for the chosen primitive (possibly none) and resets the
    candidate pointer; UseCandidate reports an empty list as a failed attempt."""

    def __init__(self, name: str, policy: GraspPolicy, k: int, oversample: int = 1,
                 validity: ActionValidity | None = None, validity_config: ActionValidityConfig | None = None,
                 fallbacks: dict[str, tuple[str, ...]] | None = None, repeat_guard=None,
                 restore_config: RestoreConfig | None = None, folded_edge: FoldedEdgeConfig | None = None,
                 line_fling: LineFlingConfig | None = None, fabric: str | None = None):
        """``validity`` filters the proposals; when None and ``validity_config`` is given, it is
        built in ``setup`` from the ``dual_arm`` the skills get (no dual_arm: no filtering).
        ``line_fling`` withholds centre-line flings of ``fabric`` above its coverage (None: never)."""
        super().__init__(name=name)
        self.line_fling = line_fling
        self.fabric = fabric
        self._line_flings_withheld = 0
        self.policy = policy
        self.k = k
        self.oversample = oversample
        self.validity = validity
        self.validity_config = validity_config
        self.fallbacks = fallbacks or {}
        self.repeat_guard = repeat_guard  # trees.config.RepeatGuardConfig or None
        # Registration-based candidates rank first when the cell provides the flat template
        # (setup(flat_template=...)); restore_config None switches them off.
        self.restore_config = restore_config
        self.restore: RestorePlanner | None = None
        # A towel with an edge folded back is flung by that edge or the one opposite first (built in setup)
        self.folded_edge_config = folded_edge
        self.folded_edge: FoldedEdgeDetector | None = None
        self.bb = self.attach_blackboard_client(name=name)
        for key in (OBS_FRAME_KEY, OBS_MASK_KEY, OBS_KEYPOINTS_KEY, PRIMITIVE_KEY, REFUSED_KEY, ACTION_LOG_KEY,
                    OBS_COVERAGE_KEY):
            self.bb.register_key(key, access=Access.READ)
        for key in (CANDIDATES_KEY, CANDIDATE_INDEX_KEY, FAILURE_REASON_KEY, SKIPPED_KEY, INVALID_KEY):
            self.bb.register_key(key, access=Access.WRITE)
        # written only when falling back to another primitive (the choice records which)
        self.bb.register_key(PRIMITIVE_KEY, access=Access.WRITE)

    def setup(self, **kwargs) -> None:
        if self.validity is None and self.validity_config is not None and kwargs.get("dual_arm") is not None:
            self.validity = ActionValidity.from_dual_arm(kwargs["dual_arm"], self.validity_config)
        template = kwargs.get("flat_template")
        if self.restore_config is not None and template is not None:
            self.restore = RestorePlanner(template, self.restore_config)
        if self.folded_edge_config is not None and template is not None:
            self.folded_edge = FoldedEdgeDetector(template, self.folded_edge_config)

    def update(self) -> Status:
        choice = self.bb.get(PRIMITIVE_KEY)
        self._line_flings_withheld = 0
        tried = []
        for primitive, restore_only in self._attempt_order(choice):
            fresh, n_proposed, n_refused, invalid = self._candidates_for(primitive, restore_only)
            tried.append(f"{primitive}: {len(fresh)} of {n_proposed} proposed "
                         f"({n_refused} already refused, {len(invalid)} invalid)")
            if primitive == "fling" and self._line_flings_withheld:
                tried[-1] += (f", {self._line_flings_withheld} centre-line flings withheld at coverage >= "
                              f"{self.line_fling.max_coverage:.2f}")
            if fresh:
                break
        if fresh and primitive != choice.primitive:
            self.bb.set(PRIMITIVE_KEY, replace(choice, primitive=primitive, fallback_from=choice.primitive,
                                               line_fling_withheld=self._line_flings_withheld > 0))
        elif not fresh:
            primitive, restore_only = self._attempt_order(choice)[0]  # report the choice's own emptiness
            fresh, n_proposed, n_refused, invalid = self._candidates_for(primitive, restore_only)
        self.bb.set(CANDIDATES_KEY, tuple(fresh))
        self.bb.set(CANDIDATE_INDEX_KEY, 0)
        self.bb.set(SKIPPED_KEY, n_refused)
        self.bb.set(INVALID_KEY, f"{len(invalid)} invalid, first: {invalid[0]}" if invalid else "")
        self.feedback_message = "; ".join(tried)
        return Status.SUCCESS

    def _cooling(self) -> bool:
        log = self.bb.get(ACTION_LOG_KEY) if self.bb.exists(ACTION_LOG_KEY) else ()
        coverage = self.bb.get(OBS_COVERAGE_KEY) if self.bb.exists(OBS_COVERAGE_KEY) else None
        return restore_cooling(log, coverage, self.restore_config)

    def _attempt_order(self, choice) -> list[tuple[str, bool]]:
        """(primitive, restore candidates only) in the order to try. A choice the restore made (a
        quasi-static action instead of Eq. 3's fling, a drag instead of Eq. 4's place) is only worth
        its restore candidates; without a valid one the choice goes back to what Eq. 3 / Eq. 4 said."""
        restored = getattr(choice, "body_in_place", False) or getattr(choice, "restore_drag", False)
        if not restored:
            return [(p, False) for p in (choice.primitive, *self.fallbacks.get(choice.primitive, ()))]
        order = [(choice.primitive, True)]
        if choice.restore_drag:
            order.append(("pick_place", choice.body_in_place))
        if choice.body_in_place:
            order.append(("fling", False))
        return order

    def _candidates_for(self, primitive: str, restore_only: bool = False):
        frame, mask = self.bb.get(OBS_FRAME_KEY), self.bb.get(OBS_MASK_KEY)
        keypoints = self.bb.get(OBS_KEYPOINTS_KEY)
        restored = [] if self.restore is None or self._cooling() else self.restore.candidates(
            frame, mask, primitive, keypoints)
        if primitive == "fling" and self.folded_edge is not None and not restore_only:
            try:
                restored = self.folded_edge.fling_candidates(frame, mask, self._last_fling_px()) + restored
            except FabricFoldError as e:
                self.bb.set(FAILURE_REASON_KEY, f"{self.name}: {e}")
        try:
            proposed = restored + ([] if restore_only else self.policy.candidates(
                frame, mask, primitive, keypoints=keypoints, k=self.k * self.oversample))
        except FabricFoldError as e:
            proposed = restored
            self.bb.set(FAILURE_REASON_KEY, f"{self.name}: {e}")
        wrong = [a.primitive for a in proposed if a.primitive != primitive]
        if wrong:
            raise FabricFoldError(f"grasp policy {getattr(self.policy, 'name', self.policy)!r} returned "
                                  f"{wrong} candidates when asked for {primitive!r}")
        if primitive == "fling" and self._withholds_line_flings():
            kept = [a for a in proposed if not is_centre_line_fling(a)]
            self._line_flings_withheld = len(proposed) - len(kept)
            proposed = kept
        refused = {_grasp_key(params) for p, params in (self.bb.get(REFUSED_KEY) if self.bb.exists(REFUSED_KEY)
                                                        else ()) if p == primitive}
        untried = [a for a in proposed if _params_or_none(a) not in refused]
        untried = self._demote_repeats(untried, primitive)
        fresh, invalid = filter_valid(self.validity, frame, mask, untried, self.k)
        return fresh, len(proposed), len(proposed) - len(untried), invalid

    def _withholds_line_flings(self) -> bool:
        if self.line_fling is None or not self.bb.exists(OBS_COVERAGE_KEY):
            return False
        return self.line_fling.withholds(self.fabric, self.bb.get(OBS_COVERAGE_KEY))

    def _last_fling_px(self) -> tuple[float, float] | None:
        """Centre of the grasp line of the last executed unfold fling, if any."""
        log = self.bb.get(ACTION_LOG_KEY) if self.bb.exists(ACTION_LOG_KEY) else ()
        for r in reversed(log):
            if r.executed and r.phase == "unfold" and isinstance(r.params, LineGraspParams):
                return tuple(r.params.center_px)
        return None

    def _demote_repeats(self, actions: list, primitive: str) -> list:
        """Candidates like a recent unproductive action of this primitive move behind the others."""
        cfg = self.repeat_guard
        if cfg is None or not cfg.enabled or not self.bb.exists(ACTION_LOG_KEY):
            return actions
        coverage = self.bb.get(OBS_COVERAGE_KEY) if self.bb.exists(OBS_COVERAGE_KEY) else None
        bad = unproductive_params(self.bb.get(ACTION_LOG_KEY), coverage, primitive, cfg)
        if not bad:
            return actions

        def repeats(a):
            params = _params_or_none(a)
            return params is not None and any(_same_grasp(params, b, cfg) for b in bad)
        return [a for a in actions if not repeats(a)] + [a for a in actions if repeats(a)]


class FallbackCandidateLeft(py_trees.behaviour.Behaviour):
    """SUCCESS when the previous attempt failed and an untried candidate of the same choice is left:
    the loop then skips the primitive draw and uses the next-best candidate."""

    def __init__(self, name: str):
        super().__init__(name=name)
        self.bb = self.attach_blackboard_client(name=name)
        for key in (FALLBACK_KEY, CANDIDATES_KEY, CANDIDATE_INDEX_KEY):
            self.bb.register_key(key, access=Access.READ)

    def update(self) -> Status:
        if not (self.bb.exists(CANDIDATES_KEY) and self.bb.exists(CANDIDATE_INDEX_KEY)):
            return Status.FAILURE
        failed_last = self.bb.exists(FALLBACK_KEY) and self.bb.get(FALLBACK_KEY)
        left = len(self.bb.get(CANDIDATES_KEY)) - self.bb.get(CANDIDATE_INDEX_KEY)
        self.feedback_message = f"{left} untried candidates"
        return Status.SUCCESS if failed_last and left > 0 else Status.FAILURE


class UseCandidate(py_trees.behaviour.Behaviour):
    """Takes the next untried candidate, writes its parameters to the skill's key and the attempt
    spec; FAILURE with a reason when none is left."""

    def __init__(self, name: str, params_config: CandidateParamsConfig | None = None):
        super().__init__(name=name)
        self.params_config = params_config or CandidateParamsConfig()
        self.bb = self.attach_blackboard_client(name=name)
        for key in (CANDIDATES_KEY, PRIMITIVE_KEY, SKIPPED_KEY, INVALID_KEY):
            self.bb.register_key(key, access=Access.READ)
        for key in (CANDIDATE_INDEX_KEY, ATTEMPT_KEY, FAILURE_REASON_KEY, *PARAMS_KEYS.values()):
            self.bb.register_key(key, access=Access.WRITE)

    def update(self) -> Status:
        candidates = self.bb.get(CANDIDATES_KEY)
        index = self.bb.get(CANDIDATE_INDEX_KEY)
        primitive = self.bb.get(PRIMITIVE_KEY).primitive
        if index >= len(candidates):
            skipped = self.bb.get(SKIPPED_KEY) if self.bb.exists(SKIPPED_KEY) else 0
            reason = f"no valid {primitive} grasp candidate" + (
                f" left after {index} tried" if index else
                f" ({skipped} proposed, all refused earlier in this scene)" if skipped else "")
            invalid = self.bb.get(INVALID_KEY) if self.bb.exists(INVALID_KEY) else ""
            if invalid and not index:
                reason += f" ({invalid})"
            self.bb.set(FAILURE_REASON_KEY, reason)
            self.feedback_message = reason
            return Status.FAILURE
        self.bb.set(CANDIDATE_INDEX_KEY, index + 1)
        try:
            params = to_skill_params(candidates[index], self.params_config)
        except FabricFoldError as e:
            self.bb.set(FAILURE_REASON_KEY, str(e))
            self.feedback_message = str(e)
            return Status.FAILURE
        self.bb.set(PARAMS_KEYS[primitive], params)
        self.bb.set(ATTEMPT_KEY, AttemptSpec("unfold", primitive, params, f"candidate {index + 1}/{len(candidates)}",
                                             source=candidates[index].source))
        self.feedback_message = f"{primitive} candidate {index + 1}/{len(candidates)}"
        return Status.SUCCESS


class IsPrimitive(py_trees.behaviour.Behaviour):
    """SUCCESS when the current choice is ``primitive`` (routes to that skill's branch)."""

    def __init__(self, name: str, primitive: str):
        super().__init__(name=name)
        self.primitive = primitive
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(PRIMITIVE_KEY, access=Access.READ)

    def update(self) -> Status:
        return Status.SUCCESS if self.bb.get(PRIMITIVE_KEY).primitive == self.primitive else Status.FAILURE
