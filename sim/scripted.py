"""Scripted arm motions for tests and benchmarks: tool positions -> IK -> Ruckig -> ``execute``.

Not a skill library (skills live in ``skills/``); this drives the world through its
``RobotBackend`` methods only, so what it measures is what a skill would cost.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.dls import DlsIK
from kinematics.errors import UnreachablePose
from kinematics.trajectory import JointLimits, TrajectoryPlanner


@dataclass(frozen=True)
class MoveReport:
    sim_s: float
    final_tool_m: dict


class ScriptedArms:
    """Moves the tools of ``world``'s arms to world positions with top-down grasp orientation."""

    def __init__(self, world, velocity_scale: float = 1.0):
        self.world = world
        self.dual_arm = world.dual_arm
        self.ik = DlsIK(self.dual_arm)
        limits = JointLimits.moveit_hard().scaled(velocity_scale) if velocity_scale != 1.0 else None
        self.planner = TrajectoryPlanner(self.dual_arm, limits=limits, ik=self.ik)

    def solve(self, arm: str, position_m, q_seed7=None) -> np.ndarray:
        pose = self.dual_arm.grasp_pose(arm, np.asarray(position_m, dtype=float))
        res = self.ik.solve(arm, pose, q_seed7)
        if not res.success:
            raise UnreachablePose(arm, position_m, res.position_error_m, res.reason)
        return np.asarray(res.q_rad)

    def goal(self, targets: dict) -> np.ndarray:
        q = self.world.joint_positions_rad().copy()
        for arm, pos in targets.items():
            s = self.dual_arm.arm_slice(arm)
            q[s] = self.solve(arm, pos, q[s])
        return q

    def run(self, trajectory) -> float:
        t0 = self.world.time_s()
        self.world.execute(trajectory)
        while self.world.step():
            pass
        return self.world.time_s() - t0

    def move(self, targets: dict) -> MoveReport:
        """Rest-to-rest joint move to tool ``targets`` {arm: (3,) world position}."""
        q0 = self.world.joint_positions_rad()
        traj = self.planner.plan(q0, self.goal(targets))
        dt = self.run(traj)
        return MoveReport(dt, {a: self.world.tool_position_m(a) for a in targets})

    def move_through(self, waypoints: list[dict]) -> float:
        """Pass through a sequence of tool targets without stopping at the intermediate ones."""
        qs = [self.world.joint_positions_rad()]
        for targets in waypoints:
            q = qs[-1].copy()
            for arm, pos in targets.items():
                s = self.dual_arm.arm_slice(arm)
                q[s] = self.solve(arm, pos, q[s])
            qs.append(q)
        return self.run(self.planner.plan_waypoints(qs, stop_at_waypoints=False))
