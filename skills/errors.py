"""Failures a skill reports in its ``SkillResult``: a typed ``FailureCategory`` for trees to
branch on, and a reason for people (the category's words, then the detail).
"""
from __future__ import annotations

from enum import Enum

from kinematics.errors import FabricFoldError


class FailureCategory(str, Enum):
    """Why a skill failed; ``NONE`` when it did not."""

    NONE = ""
    SKILL = "skill failed"
    UNREACHABLE = "unreachable"
    NO_GRASP = "no cloth grasped"
    CLEARANCE = "clearance"
    INVALID_INPUT = "invalid input"
    BACKEND = "backend"
    STOPPED_SHORT = "stopped short"


class SkillFailure(FabricFoldError):
    """A skill cannot be (or stopped being) carried out; ``reason`` is what goes to ``SkillResult``."""

    category = FailureCategory.SKILL

    def __init__(self, detail: str):
        self.detail = detail
        super().__init__(f"{self.category.value}: {detail}")

    @property
    def reason(self) -> str:
        return str(self)


class UnreachableGrasp(SkillFailure):
    category = FailureCategory.UNREACHABLE


class NoClothGrasped(SkillFailure):
    """A gripper closed on (or lost) no cloth."""

    category = FailureCategory.NO_GRASP

    def __init__(self, arm: str, detail: str = ""):
        self.arm = arm
        super().__init__(f"{arm} arm" + (f" {detail}" if detail else ""))


class ClearanceRefused(SkillFailure):
    category = FailureCategory.CLEARANCE


class InvalidSkillInput(SkillFailure):
    """Parameters, frame or mask missing or unusable (bad pixel, no depth, empty mask, ...)."""

    category = FailureCategory.INVALID_INPUT


class BackendFailure(SkillFailure):
    """The robot (or simulator) itself failed while the skill ran."""

    category = FailureCategory.BACKEND


class StoppedShort(SkillFailure):
    """The arms ended a skill's last motion farther from its trajectory's end than the tolerance
    (``skills.config.ArrivalConfig``): the motion was cut short or the arm could not follow it.
    Not a backend failure: the arms still move, so the leaf takes them back and the tree goes on."""

    category = FailureCategory.STOPPED_SHORT

    def __init__(self, motion: str, errors_rad: dict[str, float], joints: dict[str, int], tool_error_m: float,
                 tolerance_rad: float):
        self.motion = motion
        self.errors_rad = dict(errors_rad)  # arm -> largest joint error (rad)
        self.joints = dict(joints)  # arm -> the joint (1-7) with that error
        self.tool_error_m = float(tool_error_m)  # the larger tool position error
        self.tolerance_rad = float(tolerance_rad)
        arms = ", ".join(f"{arm} {err:.3f} rad (joint {self.joints[arm]})" for arm, err in self.errors_rad.items())
        super().__init__(f"the arms ended {motion!r} short of its end: {arms}, tool up to "
                         f"{self.tool_error_m * 1000:.0f} mm away; tolerance {self.tolerance_rad:.3f} rad")
