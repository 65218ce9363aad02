"""The inverse-kinematics interface: a small Protocol and its frozen result.

Implementations live beside it (``dls.py``: Pinocchio damped least squares).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from kinematics.pose import Pose


@dataclass(frozen=True)
class IKResult:
    """Outcome of one IK solve.

    ``q_rad`` is the arm's 7 joint angles (rad). When ``success`` is False, ``q_rad`` is the best
    configuration found and must not be commanded; ``reason`` says why it failed.
    """

    success: bool
    q_rad: np.ndarray
    position_error_m: float
    orientation_error_rad: float
    iterations: int
    reason: str = ""


class IKSolver(Protocol):
    """Solves a full 6D tool pose for one arm (``"left"`` or ``"right"``), world frame."""

    def solve(self, arm: str, target: Pose, q_init_rad: np.ndarray | None = None) -> IKResult: ...
