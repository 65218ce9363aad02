"""Tool targets -> joint waypoints (IK, warm-started along the path) -> checked trajectories.

The one place skills touch the kinematics layer. Every trajectory it returns has passed the
clearance check; every IK failure surfaces as ``UnreachablePose`` naming the arm and target.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from kinematics.errors import UnreachablePose
from kinematics.pose import Pose, rot_y
from kinematics.trajectory import JointLimits, TrajectoryPlanner
from skills.backend import ARMS
from skills.errors import ClearanceRefused

ToolTargets = Mapping[str, Pose]  # arm -> tool pose; arms left out keep their joints


class MotionPlanner:
    """Wraps the injected ``dual_arm``, ``ik``, ``planner`` and ``clearance`` objects."""

    def __init__(self, dual_arm, ik, planner, clearance, lean_fallback_rad: Sequence[float] = (0.2, 0.4)):
        self.lean_fallback_rad = tuple(lean_fallback_rad)
        self.dual_arm = dual_arm
        self.ik = ik
        self.planner = planner
        self.clearance = clearance
        self._planners: dict[JointLimits, TrajectoryPlanner] = {}

    # ---- kinematics -------------------------------------------------------------------------
    def solve(self, targets: ToolTargets, q_seed_rad: np.ndarray) -> np.ndarray:
        """14-vector reaching ``targets``; each arm warm-starts from its joints in ``q_seed_rad``."""
        q = np.array(q_seed_rad, dtype=float)
        for arm, pose in targets.items():
            sl = self.dual_arm.arm_slice(arm)
            result = self.ik.solve(arm, pose, q[sl])
            for lean in self.lean_fallback_rad if not result.success else ():
                # Near its base a straight-down tool runs out of J4; leaning it toward the base
                # (about the base y axis) brings those points back in reach.
                retry = self.ik.solve(arm, self._leaned(arm, pose, lean), q[sl])
                if retry.success:
                    result = retry
                    break
            if not result.success:
                raise UnreachablePose(arm, pose.position_m, result.position_error_m, result.reason)
            q[sl] = result.q_rad
        return q

    def _leaned(self, arm: str, pose: Pose, lean_rad: float) -> Pose:
        r_wb = self.dual_arm.base_pose(arm).rotation
        return Pose(pose.position_m, r_wb @ rot_y(lean_rad) @ r_wb.T @ pose.rotation)

    def chain(self, q_start_rad: np.ndarray, steps: Sequence[ToolTargets]) -> list[np.ndarray]:
        """Joint waypoints for successive tool targets, each solve seeded by the previous one so
        the arm stays on one IK branch."""
        out, q = [], np.asarray(q_start_rad, dtype=float)
        for targets in steps:
            q = self.solve(targets, q)
            out.append(q)
        return out

    def tool_positions_m(self, q_rad: np.ndarray) -> dict[str, np.ndarray]:
        q = np.asarray(q_rad, dtype=float)
        return {arm: self.dual_arm.fk(arm, q[self.dual_arm.arm_slice(arm)]).position_m for arm in ARMS}

    def tool_distance_m(self, q_a_rad: np.ndarray, q_b_rad: np.ndarray) -> float:
        """The larger of the two arms' tool position differences between two configurations."""
        a, b = self.tool_positions_m(q_a_rad), self.tool_positions_m(q_b_rad)
        return max(float(np.linalg.norm(a[arm] - b[arm])) for arm in ARMS)

    # ---- trajectories -----------------------------------------------------------------------
    def planner_with(self, limits: JointLimits | None):
        """The injected planner with ``limits`` in place of its own (same IK, Cartesian settings and
        start tolerance, and the same position-limit checks). None, or a planner without joint
        limits to replace (the kinematic test fakes), gives the injected planner itself."""
        if limits is None or getattr(self.planner, "limits", None) is None or limits == self.planner.limits:
            return self.planner
        if limits not in self._planners:
            p = self.planner
            self._planners[limits] = TrajectoryPlanner(self.dual_arm, limits=limits, ik=p.ik, cartesian=p.cartesian,
                                                       start_tolerance_rad=p.start_tolerance_rad)
        return self._planners[limits]

    def trajectory(self, q_start_rad: np.ndarray, waypoints: Sequence[np.ndarray], limits: JointLimits | None = None):
        """A time-optimal trajectory from ``q_start_rad`` through ``waypoints``, clearance-checked;
        at ``limits`` (``planner_with``) when given, else at the injected planner's.

        Raises ``ClearanceRefused`` if the clearance check refuses it, ``TrajectoryRefused`` if the
        planner does (joint limits, an unreachable point on a tool line).
        """
        path = [np.asarray(q_start_rad, dtype=float)] + [np.asarray(w, dtype=float) for w in waypoints]
        traj = self.planner_with(limits).plan_waypoints(path)
        self.check_clearance(traj)
        return traj

    def cartesian(self, q_start_rad: np.ndarray, lines: Mapping[str, Sequence[Pose]], max_speed_m_s: float):
        """Straight tool lines (a polyline per arm, k-th lines moved together), clearance-checked."""
        traj = self.planner.plan_cartesian(np.asarray(q_start_rad, dtype=float), dict(lines), ik=self.ik,
                                           max_speed_m_s=max_speed_m_s)
        self.check_clearance(traj)
        return traj

    def check_clearance(self, traj) -> None:
        report = self.clearance.check(traj)
        ok = getattr(report, "ok", report if isinstance(report, bool) else True)
        if not ok:
            reason = getattr(report, "reason", "") or f"refused: {report}"
            raise ClearanceRefused(reason.removeprefix("clearance: "))
