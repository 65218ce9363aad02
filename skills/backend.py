"""The robot interface every skill drives. ``sim.PybulletWorld`` is one implementation (structural
typing: it does not import this module); a real dual-Gen3 driver can be another.

Joint vectors are 14 long: the left arm's 7 joints, then the right arm's 7 (radians).
Everything is non-blocking: ``execute``/``hold`` start an activity, ``step`` advances it by one
control period and says whether it is still in progress.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from kinematics.camera import PinholeCamera, RGBDFrame

ARMS = ("left", "right")


@dataclass(frozen=True)
class GraspReport:
    """What closing a gripper caught: ``caught_cloth`` is the backend's own judgement."""

    arm: str
    caught_cloth: bool
    n_cloth_nodes: int = 0


class TimedJointPath(Protocol):
    """What ``execute`` follows (``kinematics.trajectory.JointTrajectory`` satisfies it)."""

    @property
    def duration_s(self) -> float: ...

    def positions_at(self, t_s: float) -> np.ndarray: ...


@runtime_checkable
class RobotBackend(Protocol):
    control_period_s: float

    def joint_positions_rad(self) -> np.ndarray:
        """Measured joint positions, (14,)."""

    def execute(self, trajectory: TimedJointPath) -> None:
        """Start following ``trajectory`` (its t = 0 must match the current joints). Non-blocking."""

    def hold(self, duration_s: float, until_settled: bool = True) -> None:
        """Start holding the arms still for up to ``duration_s`` while the world evolves; with
        ``until_settled`` the hold ends early once the cloth is at rest. Non-blocking."""

    def step(self) -> bool:
        """Advance one control period. Returns True while an ``execute``/``hold`` is in progress."""

    @property
    def busy(self) -> bool: ...

    def stop(self) -> None:
        """Cancel any motion or hold; the arms stay where they are."""

    def close_gripper(self, arm: str) -> GraspReport: ...

    def open_gripper(self, arm: str) -> None:
        """Open and release any cloth held by ``arm``."""

    def is_holding(self, arm: str) -> bool: ...

    def capture(self, camera: str = "overhead") -> RGBDFrame:
        """Render/capture an RGB-D frame from the named camera ("overhead" or "front")."""

    def camera(self, name: str = "overhead") -> PinholeCamera: ...

    def time_s(self) -> float:
        """The backend's clock (simulated seconds in the dry-run)."""
