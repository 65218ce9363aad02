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
