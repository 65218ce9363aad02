"""Pick & drag (both arms): the arm whose point is nearer the cloth-mask centre holds still; the
other drags its point away from the centre along centre -> point, then both release.

This is the paper's primitive for sleeves tucked under the body: the pinned point keeps the body
in place while the dragged point pulls the hidden part out.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import UnreachablePose
from kinematics.pose import Pose
from skills.approach import approach_and_grasp, move, release_and_retreat
from skills.backend import ARMS
from skills.base import SkillInputs, SkillLeaf
from skills.config import PickDragConfig
from skills.errors import InvalidSkillInput
from skills.geometry import line_grasp_pixels, mask_centroid_px, resolve_line_grasp
from skills.motion import MotionPlanner
from skills.params import LineGraspParams
from skills.phases import CheckHolding


@dataclass(frozen=True)
class PickDragPlan:
    phases: list
    holder: str
    dragger: str
    grasp_m: dict
    drag_target_m: np.ndarray
    drag_distance_m: float


def plan_pick_drag(motion: MotionPlanner, inputs: SkillInputs, cfg: PickDragConfig = PickDragConfig()) -> PickDragPlan:
    if inputs.mask is None:
        raise InvalidSkillInput("pick & drag needs the cloth mask (its centre decides which arm holds)")
    params: LineGraspParams = inputs.params
    da = motion.dual_arm
    bases = {arm: da.base_pose(arm).position_m for arm in ARMS}
    grasp = resolve_line_grasp(inputs.frame, params, inputs.mask, bases, cfg.grasp.geometry)
    if params.drag_to_px is not None:
        return _plan_drag_to(motion, inputs, params, grasp, cfg)
    centre = inputs.frame.camera.pixel_ray_to_plane(mask_centroid_px(inputs.mask)[None], 0.0)[0]
    dist = {arm: float(np.linalg.norm(pt[:2] - centre[:2])) for arm, (_, pt) in grasp.items()}
    holder = min(ARMS, key=lambda a: dist[a])
    dragger = "right" if holder == "left" else "left"
    start = grasp[dragger][1]
    away = start[:2] - centre[:2]
    if np.linalg.norm(away) < 1e-6:
        raise InvalidSkillInput("the drag point is at the mask centre: no direction to drag in")
    away /= np.linalg.norm(away)
    return _plan_drag(motion, inputs, params, grasp, cfg, holder, dragger, away, cfg.drag_distance_m,
                      cfg.min_drag_distance_m)


def _plan_drag(motion: MotionPlanner, inputs: SkillInputs, params: LineGraspParams, grasp: dict,
               cfg: PickDragConfig, holder: str, dragger: str, direction: np.ndarray, distance_m: float,
               min_distance_m: float) -> PickDragPlan:
    """Both arms grasp; the dragger drags along ``direction`` as far as it reaches, from
    ``distance_m`` down to ``min_distance_m`` in 5 cm steps (the holder never moves)."""
    da = motion.dual_arm
    start = grasp[dragger][1]
    poses = {arm: Pose(pt, da.grasp_rotation(arm, params.wrist_rad)) for arm, (_, pt) in grasp.items()}
    got = approach_and_grasp(motion, inputs.q_start_rad, poses, cfg.grasp)
    last_miss, q_drag, target, d = None, None, None, distance_m
    while d >= min_distance_m - 1e-9:
        target = np.array([*(start[:2] + d * direction), start[2] + cfg.drag_lift_m])
        try:
            (q_drag,) = motion.chain(got.q_end_rad, [{dragger: Pose(target, poses[dragger].rotation)}])
            break
        except UnreachablePose as e:
            last_miss, q_drag = e, None
            d -= 0.05
    if q_drag is None:
        raise last_miss
    done = release_and_retreat(motion, q_drag, ARMS, inputs.q_start_rad, cfg.grasp, lift_m=cfg.release_lift_m)
    phases = got.phases + [move(motion, got.q_end_rad, [q_drag], "drag"), CheckHolding(ARMS)] + done.phases
    return PickDragPlan(phases, holder, dragger, {a: g[1] for a, g in grasp.items()}, target, float(d))


def _plan_drag_to(motion: MotionPlanner, inputs: SkillInputs, params: LineGraspParams, grasp: dict,
                  cfg: PickDragConfig) -> PickDragPlan:
    """The first grasp pins, the second is dragged to ``params.drag_to_px`` on the table (a part
    carried back to where it belongs); the drag is cut short, in 5 cm steps, where the dragging
    arm cannot reach the whole way."""
    _, second = line_grasp_pixels(params, inputs.mask, cfg.grasp.geometry)
    dragger = min(ARMS, key=lambda a: float(np.linalg.norm(grasp[a][0] - second)))
    holder = "right" if dragger == "left" else "left"
    start = grasp[dragger][1]
    goal = inputs.frame.camera.pixel_ray_to_plane(np.asarray(params.drag_to_px, float)[None], 0.0)[0]
    if not np.all(np.isfinite(goal)):
        raise InvalidSkillInput(f"drag_to_px {params.drag_to_px!r} does not meet the table")
    along = goal[:2] - start[:2]
    full = float(np.linalg.norm(along))
    if full < 1e-3:
        raise InvalidSkillInput("the drag target is where the dragged grasp already is")
    along /= full
    return _plan_drag(motion, inputs, params, grasp, cfg, holder, dragger, along, full,
                      min(cfg.min_drag_distance_m, full))


class PickDrag(SkillLeaf):
    """py_trees leaf: ``PickDrag(name, params_key)``; parameters are ``LineGraspParams``."""

    skill_name = "pick_drag"
    params_type = LineGraspParams

    def __init__(self, name: str, params_key: str, config: PickDragConfig | None = None):
        super().__init__(name, params_key)
        self.config = config or PickDragConfig()
        self.last_plan: PickDragPlan | None = None

    def plan(self, inputs: SkillInputs) -> list:
        self.last_plan = plan_pick_drag(self.motion, inputs, self.config)
        return self.last_plan.phases
