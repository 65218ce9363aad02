"""Fling (both arms): approach, grasp, lift, stretch until taut, lift clear, swing forward, lay
the cloth down front to back while lowering, release.

Stretching is closed-loop: after each widening step the front camera's image says how far the
cloth's top edge sags between the grippers (``skills.taut``); the stretch stops when it is flat,
when it stops changing, or at ``max_width_m``. The high part of the fling is planned afterwards,
from where the arms actually are.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kinematics.errors import TrajectoryRefused, UnreachablePose
from kinematics.pose import Pose
from kinematics.trajectory import TrajectoryPlanner
from skills.approach import approach_and_grasp, move, release_and_retreat
from skills.base import SkillInputs, SkillLeaf
from skills.config import FlingConfig
from skills.errors import ClearanceRefused
from skills.geometry import resolve_line_grasp
from skills.motion import MotionPlanner
from skills.params import LineGraspParams
from skills.phases import CheckHolding, Hold, Move, Replan
from skills.taut import SagConfig, SagMeasurement, measure_sag

_ARMS = ("left", "right")


def _line_targets(motion: MotionPlanner, width_m: float, y_m: float, z_m: float, phi_rad: float,
                  center_x_m: float) -> dict[str, Pose]:
    """Both tools on a line parallel to x (left arm on the -x side), ``width_m`` apart."""
    da = motion.dual_arm
    return {"left": Pose([center_x_m - width_m / 2, y_m, z_m], da.grasp_rotation("left", phi_rad)),
            "right": Pose([center_x_m + width_m / 2, y_m, z_m], da.grasp_rotation("right", phi_rad))}


def _tilt_for(z_m: float, cfg: FlingConfig) -> float:
    # Negative phi leans the tool axis toward +x_base, i.e. inward toward the other arm.
    return -cfg.fling_tilt_rad if z_m > cfg.tilt_above_m else 0.0


@dataclass
class StretchLog:
    """Widths and the front camera's sag at each; with ``past_taut_m`` the last width (the pull
    past taut) has no sag of its own."""

    widths_m: list[float] = field(default_factory=list)
    sags_m: list[float] = field(default_factory=list)
    stop_reason: str = ""


def _swing_targets(motion: MotionPlanner, width_m: float, cfg: FlingConfig) -> list[dict[str, Pose]]:
    """Tool goals of the high part: up at the start, forward, then down and back through the lay-down
    points to the release point."""
    fwd, y0, h = cfg.forward_y_sign, cfg.start_y_m, cfg.fling_height_m
    y_front = y0 + fwd * cfg.swing_forward_m
    points = [(y0, h), (y_front, h)]
    points += [(y_front - fwd * back, z) for back, z in cfg.lay_points_m]
    points.append((y0 - fwd * cfg.swing_back_m, cfg.release_height_m))
    return [_line_targets(motion, width_m, y, z, _tilt_for(z, cfg), cfg.center_x_m) for y, z in points]


def _swing_waypoints(motion: MotionPlanner, q_now: np.ndarray, width_m: float, cfg: FlingConfig) -> list:
    """Joint waypoints (IK) of the high part; raises ``UnreachablePose`` if any is out of reach."""
    return motion.chain(q_now, _swing_targets(motion, width_m, cfg))


def _swing_and_release(motion: MotionPlanner, q_high: np.ndarray, q_front: np.ndarray, q_lay: list,
                       q_home: np.ndarray, cfg: FlingConfig) -> list:
    """From the lifted pose ``q_high`` forward to ``q_front``, down and back through ``q_lay`` (the
    lay-down points and the release), release, retreat. With ``swing_blend`` the via points are
    passed without stopping (towel seeds 0, 6, 7 with a 0.30 m forward swing: mean coverage 0.786
    blended, 0.766 resting at each)."""
    if cfg.lay_velocity_scale < 1.0:
        # The lay-down on its own, after the forward swing has come to rest at the front.
        slow = _lay_planner(motion, cfg)
        phases = [Move(_plan(motion, motion.planner, [q_high, q_front], cfg.swing_blend), "swing"),
                  Move(_plan(motion, slow, [q_front, *q_lay], cfg.swing_blend), "lay down",
                       replan=lambda q_now: _plan(motion, slow, [q_now, *q_lay], cfg.swing_blend))]
    else:
        phases = [Move(_plan(motion, motion.planner, [q_high, q_front, *q_lay], cfg.swing_blend), "swing")]
    last = phases[-1].trajectory
    q_low = last.positions_at(last.duration_s)
    return phases + release_and_retreat(motion, q_low, _ARMS, q_home, cfg.grasp).phases


def _lay_planner(motion: MotionPlanner, cfg: FlingConfig):
    """The injected planner with its joint limits scaled by ``lay_velocity_scale``. A planner
    without joint limits (the kinematic test fakes) has nothing to scale and plans it as is."""
    planner = motion.planner
    limits = getattr(planner, "limits", None)
    if cfg.lay_velocity_scale >= 1.0 or limits is None:
        return planner
    return TrajectoryPlanner(motion.dual_arm, limits=limits.scaled(cfg.lay_velocity_scale), ik=motion.ik,
                             cartesian=planner.cartesian, start_tolerance_rad=planner.start_tolerance_rad)


def _plan(motion: MotionPlanner, planner, waypoints: list, blend: bool):
    traj = planner.plan_waypoints(waypoints, stop_at_waypoints=not blend)
    motion.check_clearance(traj)
    return traj


def plan_swing(motion: MotionPlanner, q_now: np.ndarray, width_m: float, q_home: np.ndarray,
               cfg: FlingConfig) -> list:
    """From the stretched pose: lift clear, swing forward, down and back through the lay-down
    points, release, retreat.

    Without air drag the forward swing only tilts the hanging cloth (towel seed 0: far edge 0.2 m
    up at the front); it cannot throw it flat. So the tools come down near the front, where the
    cloth's far edge lands, and then go back low, laying the rest of it out behind them.
    """
    q_high, q_front, *q_lay = _swing_waypoints(motion, q_now, width_m, cfg)
    lift = [move(motion, q_now, [q_high], "lift clear of table"), Hold(cfg.hang_s, until_settled=False, label="hang")]
    return lift + _swing_and_release(motion, q_high, q_front, q_lay, q_home, cfg)


class StretchUntilTaut:
    """Widen the grasp in ``stretch_step_m`` steps until the front camera sees the cloth taut."""

    label = "stretch"

    def __init__(self, motion: MotionPlanner, cfg: FlingConfig, width_m: float, y_m: float, z_m: float,
                 sag_cfg: SagConfig = SagConfig(), log: StretchLog | None = None):
        self.motion, self.cfg, self.sag_cfg = motion, cfg, sag_cfg
        self.width_m, self.y_m, self.z_m = width_m, y_m, z_m
        self.log = log if log is not None else StretchLog()
        self._moving = False

    def _measure(self, backend) -> SagMeasurement:
        q = backend.joint_positions_rad()
        tools = self.motion.tool_positions_m(q)
        frame = backend.capture(self.cfg.front_camera)
        return measure_sag(frame, tools["left"], tools["right"], self.sag_cfg)

    def _taut(self, sag_m: float) -> str:
        if sag_m <= self.cfg.taut_sag_m:
            return f"taut: sag {sag_m * 100:.1f} cm"
        sags = self.log.sags_m
        # "Stopped changing" only counts once the edge is nearly straight: a very slack edge also
        # changes little per step.
        if len(sags) >= 2 and abs(sags[-2] - sag_m) < self.cfg.sag_settled_m and sag_m < 1.5 * self.cfg.taut_sag_m:
            return f"sag settled at {sag_m * 100:.1f} cm"
        if self.width_m >= self.cfg.max_width_m - 1e-9:
            return f"max width {self.cfg.max_width_m:.2f} m (sag {sag_m * 100:.1f} cm)"
        return ""

    def _step(self, backend) -> bool:
        """Measure; if not taut start the next widening (once taut, the one pull past taut). True
        when the stretch is over."""
        if self.log.stop_reason:  # the pull past taut has been made
            return True
        sag = self._measure(backend).sag_m
        self.log.widths_m.append(self.width_m)
        self.log.sags_m.append(sag)
        reason = self._taut(sag)
        if reason:
            self.log.stop_reason = reason
            past = min(self.width_m + self.cfg.past_taut_m, self.cfg.max_width_m)
            if past <= self.width_m + 1e-9:
                return True
            self.width_m = past
            self.log.widths_m.append(past)
            self._widen(backend)
            return False
        self.width_m = min(self.width_m + self.cfg.stretch_step_m, self.cfg.max_width_m)
        self._widen(backend)
        return False

    def _widen(self, backend) -> None:
        q = backend.joint_positions_rad()
        targets = _line_targets(self.motion, self.width_m, self.y_m, self.z_m, _tilt_for(self.z_m, self.cfg),
                                self.cfg.center_x_m)
        q_goal = self.motion.solve(targets, q)
        backend.execute(self.motion.trajectory(q, [q_goal]))

    def start(self, backend):
        self._moving = not self._step(backend)
        return ()

    def done(self, backend):
        if not self._moving:
            return True
        if backend.busy:
            return False
        self._moving = not self._step(backend)
        return not self._moving


@dataclass(frozen=True)
class FlingPlan:
    phases: list
    grasp_px: dict  # arm -> (u, v)
    grasp_m: dict  # arm -> (3,)
    start_width_m: float


def _pickup(motion: MotionPlanner, inputs: SkillInputs, grasp: dict, width0: float, phi_rad: float,
            cfg: FlingConfig) -> list:
    """Approach, grasp, lift and move to the fling line with the wrists at ``phi_rad``, as phases.
    Raises if any part, or the swing that would follow, is unreachable or refused."""
    da = motion.dual_arm
    poses = {arm: Pose(pt, da.grasp_rotation(arm, phi_rad)) for arm, (_, pt) in grasp.items()}
    got = approach_and_grasp(motion, inputs.q_start_rad, poses, cfg.grasp)
    # Up off the table first (a tall straight-down lift near the centre is out of reach), then
    # over to the fling line at the stretch height.
    lifted = {arm: Pose(p.position_m + [0, 0, cfg.pickup_height_m], p.rotation) for arm, p in poses.items()}
    stretch_start = _line_targets(motion, width0, cfg.start_y_m, cfg.lift_height_m,
                                  _tilt_for(cfg.lift_height_m, cfg), cfg.center_x_m)
    q_lift, q_stretch = motion.chain(got.q_end_rad, [lifted, stretch_start])
    # Check the high part's reach now (IK at the starting width) so an unreachable fling fails
    # before any motion; its trajectories, clearance-checked, are planned from the real stretched
    # pose after the stretch (checking them twice would double the planning time).
    _swing_waypoints(motion, q_stretch, width0, cfg)
    phases = got.phases + [
        move(motion, got.q_end_rad, [q_lift], "lift"),
        CheckHolding(_ARMS),
        move(motion, q_lift, [q_stretch], "to fling line"),
    ]
    return phases


def plan_fling(motion: MotionPlanner, inputs: SkillInputs, cfg: FlingConfig = FlingConfig(),
               log: StretchLog | None = None) -> FlingPlan:
    """The whole fling as phases. Raises ``UnreachablePose`` / ``TrajectoryRefused`` /
    ``PerceptionError`` before anything moves.

    Grasps too close together for two upright grippers (a crumpled T-shirt's shoulders, 5-12 cm
    apart) are tried again with the wrists tilted apart by each of ``close_grasp_tilts_rad``: the
    fingertips point toward each other and the gripper bodies lean away (this also extends the
    reach a little). If no tilt works, the error at the requested wrist angle is raised.
    """
    params: LineGraspParams = inputs.params
    da = motion.dual_arm
    bases = {arm: da.base_pose(arm).position_m for arm in _ARMS}
    grasp = resolve_line_grasp(inputs.frame, params, inputs.mask, bases, cfg.grasp.geometry)
    gap = float(np.linalg.norm(grasp["left"][1][:2] - grasp["right"][1][:2]))
    width0 = float(np.clip(gap, cfg.min_width_m, cfg.max_width_m))
    first_error = None
    # Only close grasps: tilting a tool near its own base toward the other arm folds the wrist
    # back over the base, a self-collision the clearance check does not model.
    tilts = cfg.close_grasp_tilts_rad if gap < cfg.close_grasp_gap_m else ()
    for tilt in (0.0, *tilts):
        try:
            # Negative phi turns each tool axis toward its own base's +x, i.e. toward the other arm.
            pickup = _pickup(motion, inputs, grasp, width0, params.wrist_rad - tilt, cfg)
            break
        except (UnreachablePose, TrajectoryRefused, ClearanceRefused) as e:
            first_error = first_error or e
    else:
        raise first_error

    stretch = StretchUntilTaut(motion, cfg, width0, cfg.start_y_m, cfg.lift_height_m, log=log)

    def swing_from_here(backend):
        return plan_swing(motion, backend.joint_positions_rad(), stretch.width_m, inputs.q_start_rad, cfg)

    phases = pickup + [stretch, Replan(swing_from_here, label="plan swing")]
    return FlingPlan(phases, {a: tuple(g[0]) for a, g in grasp.items()},
                     {a: g[1] for a, g in grasp.items()}, width0)


class Fling(SkillLeaf):
    """py_trees leaf: ``Fling(name, params_key)``; parameters are ``LineGraspParams``."""

    skill_name = "fling"
    params_type = LineGraspParams

    def __init__(self, name: str, params_key: str, config: FlingConfig | None = None):
        super().__init__(name, params_key)
        self.config = config or FlingConfig()
        self.stretch_log = StretchLog()
        self.last_plan: FlingPlan | None = None

    def plan(self, inputs: SkillInputs) -> list:
        self.stretch_log = StretchLog()
        self.last_plan = plan_fling(self.motion, inputs, self.config, self.stretch_log)
        return self.last_plan.phases
