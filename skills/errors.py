"""Failures a skill reports as a ``SkillResult`` reason.

Each carries a short machine-readable ``category`` (the reason's prefix) so trees can branch on
the kind of failure without parsing prose: "unreachable", "no cloth grasped", "clearance",
"invalid input", "backend".
"""
from __future__ import annotations

from kinematics.errors import FabricFoldError


class SkillFailure(FabricFoldError):
    """A skill cannot be (or stopped being) carried out; ``reason`` is what goes to ``SkillResult``."""

    category = "skill failed"

    def __init__(self, detail: str):
        self.detail = detail
        super().__init__(f"{self.category}: {detail}")

    @property
    def reason(self) -> str:
        return str(self)


class UnreachableGrasp(SkillFailure):
    category = "unreachable"


class NoClothGrasped(SkillFailure):
    """A gripper closed on (or lost) no cloth."""

    category = "no cloth grasped"

    def __init__(self, arm: str, detail: str = ""):
        self.arm = arm
        super().__init__(f"{arm} arm" + (f" {detail}" if detail else ""))


class ClearanceRefused(SkillFailure):
    category = "clearance"


class InvalidSkillInput(SkillFailure):
    """Parameters, frame or mask missing or unusable (bad pixel, no depth, empty mask, ...)."""

    category = "invalid input"


class BackendFailure(SkillFailure):
    """The robot (or simulator) itself failed while the skill ran."""

    category = "backend"
