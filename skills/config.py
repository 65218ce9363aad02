"""Typed settings of the primitives, with defaults calibrated from the peer systems
(FlingBot, DextAIRity, Cloth Funnels as published) and the Gen3's reach (Kinova's user guide and URDF).

Heights are of the tool pinch point above the table (m); widths are between the two grippers (m).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kinematics.errors import ConfigError
from kinematics.trajectory import JointLimits
from skills.geometry import GraspGeometryConfig

PARK_LIMITS = ("gen3_urdf", "planner")


def _require_positive(cfg, *names: str) -> None:
    for n in names:
        v = getattr(cfg, n)
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
            raise ConfigError(f"{type(cfg).__name__}.{n} must be positive and finite, got {v!r}")


@dataclass(frozen=True)
class GraspMotionConfig:
    """Approach and grasp motions shared by every primitive."""

    geometry: GraspGeometryConfig = field(default_factory=GraspGeometryConfig)
    approach_height_m: float = 0.08  # pre-grasp this far above the grasp point, then straight down
    retreat_to_start: bool = True  # end where the skill began, out of the overhead camera's view
    settle_s: float = 1.0  # after the last release: let the cloth come to rest (ends early if settled)
    # Joint limits of the two moves that neither hold nor touch cloth, the approach from where the
    # skill began (the park pose) and the retreat back to it: "gen3_urdf", the Gen3's published
    # speeds (``JointLimits.gen3_urdf``: Kinova's URDF, 1.3963 / 1.2218 rad/s, with MoveIt's
    # accelerations), or "planner", the injected planner's own limits (MoveIt's "hard" 1.33 /
    # 1.16 rad/s by default; a cell whose planner is deliberately slower should choose this).
    park_limits: str = "gen3_urdf"

    def __post_init__(self):
        _require_positive(self, "approach_height_m", "settle_s")
        if self.park_limits not in PARK_LIMITS:
            raise ConfigError(f"GraspMotionConfig.park_limits must be one of {PARK_LIMITS}, got {self.park_limits!r}")

    def park_joint_limits(self) -> JointLimits | None:
        """The limits of the approach and the retreat; None: the injected planner's."""
        return JointLimits.gen3_urdf() if self.park_limits == "gen3_urdf" else None


@dataclass(frozen=True)
class FlingConfig:
    """Fling: grasp two points, lift, stretch until taut (front camera), lift clear, swing, release.

    Defaults: ~2-3 cm stretch steps until the top edge is straight (FlingBot / Cloth Funnels),
    width <= 0.7 m, swing 0.38 m forward at 0.62 m (about the Gen3's reach there), then down and
    back through the lay-down points, laid at 0.3 of the joint speed limits, to a release 6 cm up.
    Tuned in pybullet on crumpled-towel seeds 0-9; ``python -m benchmarks.skills --only fling``
    reports them. A straight-down
    Gen3 tool tops out near 0.57 m, so above ``tilt_above_m`` the grippers lean inward by
    ``fling_tilt_rad``.
    """

    grasp: GraspMotionConfig = field(default_factory=GraspMotionConfig)
    pickup_height_m: float = 0.15  # straight up from the grasps before moving to the fling line
    # Grasps closer than close_grasp_gap_m that upright grippers cannot take (clearance refused or
    # out of reach) are tried again with the wrists tilted apart by each of these (rad) in turn.
    # Crumpled T-shirt seeds 0-9 by the shoulders (states at 0a96389): 4 of 10 flings reached the
    # swing upright only, 6 with these; the 4 left have shoulders 3-10 cm apart.
    close_grasp_gap_m: float = 0.25
    close_grasp_tilts_rad: tuple[float, ...] = (0.3, 0.6, 0.9)
    lift_height_m: float = 0.45  # stretch height: the cloth should hang mostly free of the table
    min_width_m: float = 0.30  # tilted inward, closer grippers collide (clearance check)
    max_width_m: float = 0.70
    stretch_step_m: float = 0.03
    # Top edge midpoint this close to the grippers' line = stretched. At 2.5 cm the stretch stopped
    # at 0.33 m on towel seed 3's 0.4 m edge and its far edge hung gathered (coverage 0.40; 0.64
    # at 1.5 cm and at 1 cm).
    taut_sag_m: float = 0.015
    sag_settled_m: float = 0.01  # ... or the sag changed less than this over one step
    # Once taut, widen this much more in one move (capped at max_width_m). The hanging sim cloth
    # narrows toward its free edge, less so the wider its top edge is held (towel seed 7 by its
    # 0.5 m edge: far corners 0.24 m apart at 0.30 m, 0.45 m at 0.60 m). Towel seeds 2, 3, 6, 8:
    # mean coverage 0.661 at 0, 0.713 at 0.03, 0.661 at 0.06 (seed 3 fell to 0.53).
    past_taut_m: float = 0.03
    fling_height_m: float = 0.62
    tilt_above_m: float = 0.40
    fling_tilt_rad: float = 0.6  # inward lean of the tool for the high part of the fling
    center_x_m: float = 0.0  # where the fling happens (world), between the arms
    start_y_m: float = -0.05
    forward_y_sign: float = 1.0  # swing toward +y (away from the front camera side is -y)
    hang_s: float = 0.3  # let the lifted cloth stop swinging before the fling
    # Pass through the swing's via points without stopping (False: rest at each of them).
    swing_blend: bool = True
    swing_forward_m: float = 0.38  # 0.45 is out of the left arm's reach at 0.62 m
    # (back from the front point, height) of the tools between the forward swing and the release:
    # lay the cloth down front to back. Without air drag the swing cannot throw the towel flat; a
    # fast back-and-down pull from the front drags its far edge back with it (seed 0: lands
    # 0.33 m long of 0.5), dropping straight down piles it under the tools. From 0.45 m the tools
    # run about straight to the release, going back about as fast as they come down, so the cloth
    # is laid about as fast as it touches down; the earlier (0.05, 0.40), (0.25, 0.20) came down
    # 0.22 m almost in place first and a 0.5 m drop piled its free edge at the front. Towel
    # seeds 2, 3, 6, 8 with past_taut_m 0.03: mean coverage 0.713 -> 0.738; the six other seeds:
    # 0.720 (old defaults) -> 0.719, i.e. no gain there.
    lay_points_m: tuple[tuple[float, float], ...] = ((0.05, 0.45), (0.30, 0.25))
    # The lay-down (front point to release) at this fraction of the joint speed limits, planned on
    # its own after the forward swing (which stops at the front). Laid fast, the far edge landed
    # behind the tools while the hanging cloth swung back, was dragged forward and then back 0.1 m
    # and folded (towel seed 0: landed 0.44 m long of 0.5, 18 % of the area folded over); laid at
    # 0.3 it stays where it touched down (0.50 m long, 10 % folded): coverage 0.682 -> 0.763. Towel
    # seeds 0, 1, 3, 5, 6 (tuned on): mean 0.714 at 1.0, 0.735 at 0.3, 0.699 at 0.15; seeds 2, 4,
    # 7, 8, 9 (not tuned on): 0.797 -> 0.829; all ten 0.756 -> 0.782; held-out seeds 10-19: 0.783 ->
    # 0.813 (9 of 10 better or equal). About 4 s more per fling (docs/results/cycle-time).
    lay_velocity_scale: float = 0.3
    swing_back_m: float = 0.15
    release_height_m: float = 0.06
    front_camera: str = "front"

    def __post_init__(self):
        _require_positive(self, "pickup_height_m", "lift_height_m", "min_width_m", "max_width_m", "stretch_step_m",
                          "taut_sag_m", "sag_settled_m", "fling_height_m", "swing_forward_m",
                          "swing_back_m", "release_height_m", "close_grasp_gap_m")
        if not all(np.isfinite(t) and 0 < t < np.pi / 2 for t in self.close_grasp_tilts_rad):
            raise ConfigError(f"FlingConfig.close_grasp_tilts_rad must lie in (0, pi/2), got {self.close_grasp_tilts_rad}")
        if not (np.isfinite(self.past_taut_m) and self.past_taut_m >= 0):
            raise ConfigError(f"FlingConfig.past_taut_m must be >= 0, got {self.past_taut_m}")
        if self.min_width_m >= self.max_width_m:
            raise ConfigError(f"FlingConfig.min_width_m {self.min_width_m} must be below max_width_m {self.max_width_m}")
        if abs(self.forward_y_sign) != 1.0:
            raise ConfigError(f"FlingConfig.forward_y_sign must be +1 or -1, got {self.forward_y_sign}")
        for point in self.lay_points_m:
            ok = (isinstance(point, tuple) and len(point) == 2 and all(np.isfinite(v) for v in point)
                  and point[0] >= 0 and point[1] > 0)
            if not ok:
                raise ConfigError("FlingConfig.lay_points_m must hold (back_m >= 0, height_m > 0) pairs, "
                                  f"got {point!r}")
        if not (np.isfinite(self.lay_velocity_scale) and 0 < self.lay_velocity_scale <= 1):
            raise ConfigError(f"FlingConfig.lay_velocity_scale must be in (0, 1], got {self.lay_velocity_scale}")


@dataclass(frozen=True)
class PickPlaceConfig:
    """Lift 0.15-0.25 m, place about 5 cm above the table (as FlingBot and Cloth Funnels do)."""

    grasp: GraspMotionConfig = field(default_factory=GraspMotionConfig)
    lift_height_m: float = 0.18
    place_height_m: float = 0.04

    def __post_init__(self):
        _require_positive(self, "lift_height_m", "place_height_m")


@dataclass(frozen=True)
class PickDragConfig:
    """One arm pins a point near the mask centre, the other drags its point away along
    centre -> point at grasp height (plus ``drag_lift_m`` so the fingertips clear the table)."""

    grasp: GraspMotionConfig = field(default_factory=GraspMotionConfig)
    # 0.15 m, not 0.20: a tucked sleeve comes out 0.15-0.16 m short of its flat distance from the
    # holder (v7 states), and pulling 0.20 m stretched it 4-5 cm past flat and dragged the body
    # after it (seed 17: 0.781 -> 0.603 at 0.20, 0.860 at 0.15; seeds 0-19 mean 0.812 -> 0.837,
    # held-out seeds 20-29 0.777 -> 0.802, `python -m benchmarks.skills --only drag`).
    drag_distance_m: float = 0.15
    min_drag_distance_m: float = 0.05  # shorten toward this when the full drag is out of reach
    drag_lift_m: float = 0.02
    release_lift_m: float = 0.06

    def __post_init__(self):
        _require_positive(self, "drag_distance_m", "min_drag_distance_m", "release_lift_m")
        if self.min_drag_distance_m > self.drag_distance_m:
            raise ConfigError("PickDragConfig.min_drag_distance_m must not exceed drag_distance_m")


@dataclass(frozen=True)
class FoldConfig:
    """Two pick & places at once, each held edge carried on a half circle about the fold line."""

    grasp: GraspMotionConfig = field(default_factory=GraspMotionConfig)
    place_height_m: float = 0.02
    # Arc height, as a fraction of half the pick -> place distance (0.6-1.0 measured: the crease
    # creeps toward the places as it grows).
    arc_radius_fraction: float = 0.75
    # How far across the arc reaches, same unit; None: as far as it rises (a circle), except that a
    # circle whose last via point passes within low_arc_m of the place height reaches the place
    # (skills.fold.fold_arc_m: a flat last leg drags the cloth it has laid down).
    arc_span_fraction: float | None = None
    low_arc_m: float = 0.03
    arc_angles_deg: tuple[float, ...] = (30.0, 90.0, 150.0)  # via points on the half circle
    # Release this much short of each place point, toward its pick: the crease creeps toward the
    # places as the edge comes down (towel midline fold, 10 seeds: mean mirror error 2.9 cm at 0,
    # seeds 1 and 5: 3.2 / 3.1 cm at 0 -> 1.4 / 1.3 cm at 1.5 cm, 0.6 / 0.6 cm at 3 cm, where the
    # corners themselves end 4.8 cm off).
    place_short_m: float = 0.015

    def __post_init__(self):
        _require_positive(self, "place_height_m", "arc_radius_fraction", "low_arc_m")
        if self.arc_span_fraction is not None and not (np.isfinite(self.arc_span_fraction)
                                                       and 0 < self.arc_span_fraction <= 1.0):
            raise ConfigError(f"FoldConfig.arc_span_fraction must be in (0, 1] (1: the arc ends over the place), "
                              f"got {self.arc_span_fraction}")
        if not (np.isfinite(self.place_short_m) and self.place_short_m >= 0):
            raise ConfigError(f"FoldConfig.place_short_m must be >= 0, got {self.place_short_m}")
        if not all(0 < a < 180 for a in self.arc_angles_deg) or list(self.arc_angles_deg) != sorted(self.arc_angles_deg):
            raise ConfigError(f"FoldConfig.arc_angles_deg must increase within (0, 180), got {self.arc_angles_deg}")


@dataclass(frozen=True)
class ArrivalConfig:
    """How near to its trajectory's end a skill's last motion must leave the arms
    (``skills.base.SkillLeaf``; a cell may pass its own as ``tree.setup(arrival=...)``)."""

    # The dry-run's start tolerance (sim.world.WorldConfig.start_tolerance_rad): an arm left farther
    # off could not start a motion planned from where the skill meant to leave it. Tracking stays far
    # inside it: over benchmarks.skills' pick & place and fold on seed 0 and flings of towel seed 0
    # and T-shirt seed 1 in the dry-run, 31 motions ended at most 0.0017 rad off (a fling's lay-down,
    # cloth in hand) and every skill's last one (the retreat) 0.000 rad.
    tolerance_rad: float = 0.02

    def __post_init__(self):
        _require_positive(self, "tolerance_rad")


__all__ = [
    "GraspMotionConfig", "FlingConfig", "PickPlaceConfig", "PickDragConfig", "FoldConfig", "ArrivalConfig"]
