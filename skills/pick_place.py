"""Pick & place: grasp, lift, carry, lower, release. One arm (the one that reaches both points
better), or both at once, each carrying its own point (``PickPlaceParams.pick2_px``), so that an
edge held at both ends moves as one (``GeometricGraspConfig.edge_pull_px``)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import UnreachablePose
from kinematics.pose import Pose
from skills.approach import approach_and_grasp, at_height, move, release_and_retreat
from skills.backend import ARMS
from skills.base import SkillInputs, SkillLeaf
from skills.config import PickPlaceConfig
from skills.errors import InvalidSkillInput
from skills.geometry import assign_arms, grasp_point_m, place_point_m
from skills.motion import MotionPlanner
from skills.params import PickPlaceParams
from skills.phases import CheckHolding


# Top-down reach at table height ends ~0.72 m from the base (Gen3 link lengths, Kinova's URDF).
_SURELY_OUT_OF_REACH_M = 0.85


@dataclass(frozen=True)
class PickPlacePlan:
    phases: list
    arm: str
    pick_m: np.ndarray
    place_m: np.ndarray


def plan_pick_place(motion: MotionPlanner, inputs: SkillInputs,
                    cfg: PickPlaceConfig = PickPlaceConfig()) -> PickPlacePlan:
    params: PickPlaceParams = inputs.params
    if (params.pick2_px is None) != (params.place2_px is None):
        raise InvalidSkillInput("a two-arm pick & place needs both pick2_px and place2_px")
    if params.pick2_px is not None:
        return _plan_two_arm(motion, inputs, cfg)
    if params.arm is not None and params.arm not in ARMS:
        raise InvalidSkillInput(f"arm must be one of {ARMS} or None, got {params.arm!r}")
    da = motion.dual_arm
    pick_m = grasp_point_m(inputs.frame, params.pick_px, cfg.grasp.geometry)
    place_m = place_point_m(inputs.frame, params.place_px, cfg.place_height_m)
    rot = {arm: da.grasp_rotation(arm, params.wrist_rad) for arm in ARMS}
    arms = (params.arm,) if params.arm else ARMS
    places = {arm: Pose(place_m, rot[arm]) for arm in arms}
    arm = choose_arm(motion, pick_m, places, rot, inputs.q_start_rad, arms)
    pick = Pose(pick_m, rot[arm])
    got = approach_and_grasp(motion, inputs.q_start_rad, {arm: pick}, cfg.grasp)
    lift_z = max(pick_m[2], place_m[2]) + _lift_m(params, cfg)
    up, over, down = ({arm: at_height(pick, lift_z)}, {arm: at_height(places[arm], lift_z)}, {arm: places[arm]})
    q_up, q_over, q_down = motion.chain(got.q_end_rad, [up, over, down])
    done = release_and_retreat(motion, q_down, (arm,), inputs.q_start_rad, cfg.grasp)
    phases = got.phases + [
        move(motion, got.q_end_rad, [q_up], "lift"),
        CheckHolding((arm,)),
        move(motion, q_up, [q_over], "carry"),
        move(motion, q_over, [q_down], "lower"),
    ] + done.phases
    return PickPlacePlan(phases, arm, pick_m, place_m)


def _lift_m(params: PickPlaceParams, cfg: PickPlaceConfig) -> float:
    lift = cfg.lift_height_m if params.lift_m is None else params.lift_m
    if not (np.isfinite(lift) and lift > 0):
        raise InvalidSkillInput(f"lift_m must be positive and finite, got {params.lift_m!r}")
    return lift


def _plan_two_arm(motion: MotionPlanner, inputs: SkillInputs, cfg: PickPlaceConfig) -> PickPlacePlan:
    """Both arms: each grasps its pick, both lift, carry and lower together, both release."""
    params: PickPlaceParams = inputs.params
    da = motion.dual_arm
    picks = np.stack([grasp_point_m(inputs.frame, p, cfg.grasp.geometry) for p in (params.pick_px, params.pick2_px)])
    places = np.stack([place_point_m(inputs.frame, p, cfg.place_height_m) for p in (params.place_px, params.place2_px)])
    which = assign_arms(picks, {arm: da.base_pose(arm).position_m for arm in ARMS})
    rot = {arm: da.grasp_rotation(arm, params.wrist_rad) for arm in ARMS}
    pick = {arm: Pose(picks[i], rot[arm]) for arm, i in which.items()}
    place = {arm: Pose(places[i], rot[arm]) for arm, i in which.items()}
    got = approach_and_grasp(motion, inputs.q_start_rad, pick, cfg.grasp)
    lift_z = float(max(picks[:, 2].max(), places[:, 2].max())) + _lift_m(params, cfg)
    up = {arm: at_height(pick[arm], lift_z) for arm in which}
    over = {arm: at_height(place[arm], lift_z) for arm in which}
    q_up, q_over, q_down = motion.chain(got.q_end_rad, [up, over, dict(place)])
    arms = tuple(a for a in ARMS if a in which)
    done = release_and_retreat(motion, q_down, arms, inputs.q_start_rad, cfg.grasp)
    phases = got.phases + [
        move(motion, got.q_end_rad, [q_up], "lift"),
        CheckHolding(arms),
        move(motion, q_up, [q_over], "carry"),
        move(motion, q_over, [q_down], "lower"),
    ] + done.phases
    first = next(a for a, i in which.items() if i == 0)
    return PickPlacePlan(phases, first, picks[0], places[0])


def choose_arm(motion: MotionPlanner, pick_m: np.ndarray, places: dict[str, Pose], rot: dict[str, np.ndarray],
               q_start: np.ndarray, arms=ARMS) -> str:
    """The arm that reaches both points with the most margin: among arms whose IK solves pick and
    place, the one whose farther point is nearer its base. Raises the closest miss if none can."""
    best, best_score, misses = None, np.inf, []
    for arm in arms:
        base = motion.dual_arm.base_pose(arm).position_m[:2]
        far = max(np.linalg.norm(pick_m[:2] - base), np.linalg.norm(places[arm].position_m[:2] - base))
        if far > _SURELY_OUT_OF_REACH_M and len(arms) > 1:
            continue  # skip a hopeless IK (20 restarts, the bulk of the planning time)
        try:
            motion.chain(q_start, [{arm: Pose(pick_m, rot[arm])}, {arm: places[arm]}])
        except UnreachablePose as e:
            misses.append(e)
            continue
        if far < best_score:
            best, best_score = arm, far
    if best is None:
        if not misses:  # every arm skipped: let the nearer one's IK say why
            return choose_arm(motion, pick_m, places, rot, q_start, arms[:1])
        raise min(misses, key=lambda e: e.residual_m)
    return best


class PickPlace(SkillLeaf):
    """py_trees leaf: ``PickPlace(name, params_key)``; parameters are ``PickPlaceParams``."""

    skill_name = "pick_place"
    params_type = PickPlaceParams

    def __init__(self, name: str, params_key: str, config: PickPlaceConfig | None = None):
        super().__init__(name, params_key)
        self.config = config or PickPlaceConfig()
        self.last_plan: PickPlacePlan | None = None

    def plan(self, inputs: SkillInputs) -> list:
        self.last_plan = plan_pick_place(self.motion, inputs, self.config)
        return self.last_plan.phases
