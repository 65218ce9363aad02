"""Fold (both arms at once): two simultaneous pick & places, each along an arc over the fold line;
or one arm's pick & place along the same arc (a T-shirt sleeve onto the body)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.pose import Pose
from skills.approach import approach_and_grasp, move, release_and_retreat
from skills.backend import ARMS
from skills.base import SkillInputs, SkillLeaf
from skills.config import FoldConfig
from skills.errors import InvalidSkillInput
from skills.geometry import assign_arms, grasp_point_m, place_point_m
from skills.motion import MotionPlanner
from skills.params import FoldParams
from skills.phases import CheckHolding
from skills.pick_place import choose_arm


@dataclass(frozen=True)
class FoldPlan:
    phases: list
    pick_m: dict  # arm -> (3,)
    place_m: dict  # arm -> (3,)


def fold_arc_m(pick_m: np.ndarray, place_m: np.ndarray, cfg: FoldConfig = FoldConfig()) -> list[np.ndarray]:
    """Via points (3,) of the held edge at ``cfg.arc_angles_deg``: half an ellipse over the fold line
    (centred between pick and place) rising ``arc_radius_fraction`` of half the pick -> place
    distance and reaching ``arc_span_fraction`` of it across (None: as far as it rises, a circle).
    A circle whose last via point would pass within ``low_arc_m`` of the place height spans all the
    way to the place instead, so that its last leg comes down onto the place.

    The height keeps the carried half slack: a path farther from the crease than the half's own
    length drags the crease, and the half that should stay, along with it. On a short fold the
    circle's last via point sits barely above the place, and its flat last leg dragged the slack
    cloth it had laid down, and the layers under it, toward the places (flat towel, seed 0,
    second fold, 9 cm halves: last via point 1.4 cm above the place; the bottom layers slid
    2.3 cm with the circle, 1.8 cm spanning to the place). The first fold's 18 cm halves pass
    4.8 cm above it and keep the circle: spanning to the place there crept its crease (mirror
    error 1.4 -> 2.6 cm, ``benchmarks.skills`` midline fold).
    """
    p0, p1 = np.asarray(pick_m, dtype=float), np.asarray(place_m, dtype=float)
    centre, half = 0.5 * (p0 + p1), 0.5 * (p1 - p0)
    rise = cfg.arc_radius_fraction * float(np.linalg.norm(half[:2]))
    angles = np.deg2rad(cfg.arc_angles_deg)
    span = cfg.arc_span_fraction
    if span is None:
        low = rise * np.sin(angles[-1]) < cfg.place_height_m + cfg.low_arc_m
        span = 1.0 if low else cfg.arc_radius_fraction
    out = []
    for angle in angles:
        pos = centre - np.cos(angle) * span * half
        pos[2] = max(rise * np.sin(angle), cfg.place_height_m)
        out.append(pos)
    return out


def _one_arm(motion: MotionPlanner, inputs: SkillInputs, pick_m: np.ndarray, place_m: np.ndarray,
             rot: dict) -> dict[str, int]:
    """The arm that reaches a one-arm fold's pick and place better (as pick & place chooses)."""
    places = {arm: Pose(place_m, rot[arm]) for arm in ARMS}
    return {choose_arm(motion, pick_m, places, rot, inputs.q_start_rad): 0}


def plan_fold(motion: MotionPlanner, inputs: SkillInputs, cfg: FoldConfig = FoldConfig()) -> FoldPlan:
    params: FoldParams = inputs.params
    n_pairs = len(params.picks_px)
    if n_pairs not in (1, 2) or len(params.places_px) != n_pairs:
        raise InvalidSkillInput(f"a fold needs two picks and two places (or one of each), got "
                                f"{len(params.picks_px)} and {len(params.places_px)}")
    da = motion.dual_arm
    picks = np.stack([grasp_point_m(inputs.frame, p, cfg.grasp.geometry) for p in params.picks_px])
    places = np.stack([place_point_m(inputs.frame, p, cfg.place_height_m) for p in params.places_px])
    rot = {arm: da.grasp_rotation(arm, 0.0) for arm in ARMS}
    if n_pairs == 2:
        which = assign_arms(picks, {arm: da.base_pose(arm).position_m for arm in ARMS})
    elif params.arm is not None:
        if params.arm not in ARMS:
            raise InvalidSkillInput(f"arm must be one of {ARMS} or None, got {params.arm!r}")
        which = {params.arm: 0}
    else:
        which = _one_arm(motion, inputs, picks[0], places[0], rot)
    arms = tuple(a for a in ARMS if a in which)
    pick = {arm: Pose(picks[i], rot[arm]) for arm, i in which.items()}
    place = {}
    for arm, i in which.items():
        # Release a little short of the place point: the crease creeps toward the places while
        # the held edge comes down, which leaves the folded half that much too far out.
        toward = picks[i][:2] - places[i][:2]
        n = float(np.linalg.norm(toward))
        shift = np.zeros(3)
        if n > 1e-9:
            shift[:2] = toward / n * min(cfg.place_short_m, 0.5 * n)
        place[arm] = Pose(places[i] + shift, rot[arm])
    got = approach_and_grasp(motion, inputs.q_start_rad, pick, cfg.grasp)

    arcs = {a: fold_arc_m(pick[a].position_m, place[a].position_m, cfg) for a in arms}
    steps = [{a: Pose(arcs[a][k], rot[a]) for a in arms} for k in range(len(cfg.arc_angles_deg))] + [dict(place)]
    q_arc = motion.chain(got.q_end_rad, steps)
    done = release_and_retreat(motion, q_arc[-1], arms, inputs.q_start_rad, cfg.grasp)
    phases = got.phases + [
        move(motion, got.q_end_rad, [q_arc[0]], "lift"),
        CheckHolding(arms),
        move(motion, q_arc[0], q_arc[1:], "fold over"),
    ] + done.phases
    return FoldPlan(phases, {a: pick[a].position_m for a in arms}, {a: place[a].position_m for a in arms})


class Fold(SkillLeaf):
    """py_trees leaf: ``Fold(name, params_key)``; parameters are ``FoldParams``."""

    skill_name = "fold"
    params_type = FoldParams

    def __init__(self, name: str, params_key: str, config: FoldConfig | None = None):
        super().__init__(name, params_key)
        self.config = config or FoldConfig()
        self.last_plan: FoldPlan | None = None

    def plan(self, inputs: SkillInputs) -> list:
        self.last_plan = plan_fold(self.motion, inputs, self.config)
        return self.last_plan.phases
