"""Motions every primitive shares: approach from above and grasp; release and retreat."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from kinematics.pose import Pose
from kinematics.trajectory import JointLimits
from skills.config import GraspMotionConfig
from skills.motion import MotionPlanner
from skills.phases import CloseGrippers, Hold, Move, OpenGrippers


def raised(pose: Pose, dz_m: float) -> Pose:
    return Pose(pose.position_m + np.array([0.0, 0.0, dz_m]), pose.rotation)


def at_height(pose: Pose, z_m: float) -> Pose:
    p = pose.position_m.copy()
    p[2] = z_m
    return Pose(p, pose.rotation)


def move(motion: MotionPlanner, q_from: np.ndarray, waypoints: Sequence[np.ndarray], label: str,
         limits: JointLimits | None = None) -> Move:
    """A checked trajectory through ``waypoints`` that re-plans itself from the measured joints;
    at ``limits`` when given (``MotionPlanner.planner_with``)."""
    goals = [np.asarray(w, dtype=float) for w in waypoints]
    return Move(motion.trajectory(q_from, goals, limits), label,
                replan=lambda q_now: motion.trajectory(q_now, goals, limits))


@dataclass(frozen=True)
class PlannedPhases:
    phases: list
    q_end_rad: np.ndarray  # the joints the phases leave the arms at (as planned)


def approach_and_grasp(motion: MotionPlanner, q_start: np.ndarray, grasps: Mapping[str, Pose],
                       cfg: GraspMotionConfig) -> PlannedPhases:
    """Above each grasp pose by ``approach_height_m`` (at ``cfg.park_joint_limits()``: no cloth is
    held or touched on the way), straight down, close and check cloth."""
    above = {arm: raised(pose, cfg.approach_height_m) for arm, pose in grasps.items()}
    q_above, q_grasp = motion.chain(q_start, [above, dict(grasps)])
    return PlannedPhases([
        move(motion, q_start, [q_above], "approach", cfg.park_joint_limits()),
        move(motion, q_above, [q_grasp], "descend"),
        CloseGrippers(tuple(grasps), require_cloth=True, label="grasp"),
    ], q_grasp)


def release_and_retreat(motion: MotionPlanner, q_now: np.ndarray, arms: Sequence[str], q_home: np.ndarray,
                        cfg: GraspMotionConfig, lift_m: float | None = None) -> PlannedPhases:
    """Open, let the cloth settle, lift the tools clear, and (optionally) go back to ``q_home`` (at
    ``cfg.park_joint_limits()``, the tools clear of the cloth)."""
    tools = {arm: motion.dual_arm.fk(arm, q_now[motion.dual_arm.arm_slice(arm)]) for arm in arms}
    up = {arm: raised(p, cfg.approach_height_m if lift_m is None else lift_m) for arm, p in tools.items()}
    (q_up,) = motion.chain(q_now, [up])
    phases = [OpenGrippers(tuple(arms)), Hold(cfg.settle_s, until_settled=True, label="settle"),
              move(motion, q_now, [q_up], "lift clear")]
    q_end = q_up
    if cfg.retreat_to_start:
        phases.append(move(motion, q_up, [q_home], "retreat", cfg.park_joint_limits()))
        q_end = np.asarray(q_home, dtype=float)
    return PlannedPhases(phases, q_end)
