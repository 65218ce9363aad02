"""Fast straight tool lines for dynamic motions (the fling's swing).

IK at a few points along each arm's line (warm-started point to point), a C2 cubic spline through
them in joint space (``kinematics.spline.CubicPath``), and a min-jerk time scaling whose duration is
the shortest that keeps every joint within its velocity and acceleration limits. Knots every few
centimetres keep the tool within millimetres of the line; the min-jerk profile then reaches the
Gen3's joint-limited tool speed, where the planner's general straight-line timing is far slower.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from kinematics.errors import ConfigError
from kinematics.pose import Pose
from kinematics.spline import CubicPath
from skills.motion import MotionPlanner

# Peaks of the min-jerk profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and its derivatives.
_PEAK_DS = 1.875
_PEAK_DDS = 5.7735


def _min_jerk(tau: float) -> float:
    return tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


@dataclass(frozen=True)
class MinJerkPath:
    """A joint path q(u), u in [0, 1], traversed rest-to-rest by a min-jerk profile in ``duration_s``."""

    path: CubicPath
    duration_s: float

    def positions_at(self, t_s: float) -> np.ndarray:
        tau = min(max(t_s / self.duration_s, 0.0), 1.0) if self.duration_s > 0 else 1.0
        return self.path.evaluate(_min_jerk(tau))


@dataclass(frozen=True)
class ChainedPaths:
    """Paths run one after the other (each starts where the previous ended)."""

    parts: tuple

    @property
    def duration_s(self) -> float:
        return float(sum(p.duration_s for p in self.parts))

    def positions_at(self, t_s: float) -> np.ndarray:
        for p in self.parts[:-1]:
            if t_s <= p.duration_s:
                return p.positions_at(t_s)
            t_s -= p.duration_s
        return self.parts[-1].positions_at(t_s)


def min_jerk_duration_s(path: CubicPath, velocity_rad_s: np.ndarray, acceleration_rad_s2: np.ndarray,
                        n_samples: int = 64) -> float:
    """Shortest min-jerk duration keeping |q_dot| <= v and |q_ddot| <= a for every joint.

    q_dot = q' s_dot and q_ddot = q'' s_dot^2 + q' s_ddot, with s_dot <= 1.875 / T and
    s_ddot <= 5.77 / T^2 (a bound: the peaks do not coincide, so it is slightly conservative).
    """
    u = np.linspace(0.0, 1.0, n_samples)
    d1 = np.max(np.abs(path.evaluate(u, 1)), axis=0)
    d2 = np.max(np.abs(path.evaluate(u, 2)), axis=0)
    t_vel = np.max(_PEAK_DS * d1 / velocity_rad_s)
    t_acc = np.sqrt(np.max((_PEAK_DS ** 2 * d2 + _PEAK_DDS * d1) / acceleration_rad_s2))
    return float(max(t_vel, t_acc, 1e-3))


def tool_lines(motion: MotionPlanner, q_start_rad: np.ndarray, lines: Sequence[Mapping[str, Pose]],
               velocity_rad_s: np.ndarray, acceleration_rad_s2: np.ndarray, knot_spacing_m: float = 0.05,
               time_scale: float = 1.0) -> ChainedPaths:
    """Rest-to-rest straight tool lines through successive ``{arm: Pose}`` goals (both arms move
    their k-th lines together). Raises ``UnreachablePose`` if a point on a line is out of reach.

    ``time_scale`` >= 1 slows every line down uniformly (1 = as fast as the joint limits allow).
    """
    if knot_spacing_m <= 0 or time_scale < 1.0:
        raise ConfigError(f"knot_spacing_m must be > 0 and time_scale >= 1, got {knot_spacing_m}, {time_scale}")
    da = motion.dual_arm
    q = np.asarray(q_start_rad, dtype=float)
    parts = []
    for goals in lines:
        starts = {arm: da.fk(arm, q[da.arm_slice(arm)]) for arm in goals}
        length = max(float(np.linalg.norm(goals[a].position_m - starts[a].position_m)) for a in goals)
        n = max(2, int(np.ceil(length / knot_spacing_m)))
        steps = []
        for k in range(1, n + 1):
            f = k / n
            steps.append({arm: Pose(starts[arm].position_m + f * (g.position_m - starts[arm].position_m),
                                    _slerp(starts[arm].rotation, g.rotation, f)) for arm, g in goals.items()})
        knots = [q] + motion.chain(q, steps)
        path = CubicPath.through(np.stack(knots))
        parts.append(MinJerkPath(path, time_scale * min_jerk_duration_s(path, velocity_rad_s, acceleration_rad_s2)))
        q = knots[-1]
    return ChainedPaths(tuple(parts))


def _slerp(r0: np.ndarray, r1: np.ndarray, f: float) -> np.ndarray:
    """Rotation a fraction ``f`` of the way from ``r0`` to ``r1`` (about the relative axis)."""
    rel = r0.T @ r1
    angle = np.arccos(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0))
    if angle < 1e-9:
        return r0.copy()
    axis = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]]) / (2 * np.sin(angle))
    a = f * angle
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return r0 @ (np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k)
