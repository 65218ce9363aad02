"""Skill parameters (image space, as the paper defines them) and the skill result.

Trees write parameters to the blackboard; skill leaves read them. Observation keys that skill
leaves also read (written by the perception leaves): ``/observation/frame`` (RGBDFrame, for
deprojection) and ``/observation/mask`` (bool H x W fabric mask, for omega = None).
"""
from __future__ import annotations

from dataclasses import dataclass

from skills.errors import FailureCategory

OBS_FRAME_KEY = "/observation/frame"
OBS_MASK_KEY = "/observation/mask"
SKILL_RESULT_KEY = "/skill/result"


@dataclass(frozen=True)
class LineGraspParams:
    """Fling and pick & drag: (C, theta, omega, phi).

    Two grasp pixels on the line through ``center_px`` at ``angle_rad`` (from +u toward +v),
    ``width_px`` apart, or at the fabric mask's extremes on that line when ``width_px`` is None.
    ``wrist_rad`` is phi, the tool rotation about the base y axis.
    ``drag_to_px`` (pick & drag only): the first grasp pins, the second is dragged to this pixel
    (None: the second grasp farther from the mask centre is dragged away from it).
    """

    center_px: tuple[float, float]
    angle_rad: float
    width_px: float | None = None
    wrist_rad: float = 0.0
    drag_to_px: tuple[float, float] | None = None


@dataclass(frozen=True)
class PickPlaceParams:
    """Pick & place; ``arm=None`` lets the skill choose the arm that reaches both better; with
    ``pick2_px`` / ``place2_px`` both arms carry one point each at the same time.
    ``lift_m`` (above the higher of pick and place) overrides the skill's configured lift: a fold
    carries its edge low so the rest of the garment is not dragged along."""

    pick_px: tuple[float, float]
    place_px: tuple[float, float]
    wrist_rad: float = 0.0
    arm: str | None = None
    lift_m: float | None = None
    # Both arms at once: the other arm picks at pick2_px and places at place2_px while the first
    # does its own (``arm`` is then ignored; the skill assigns arms to picks by reach).
    pick2_px: tuple[float, float] | None = None
    place2_px: tuple[float, float] | None = None


@dataclass(frozen=True)
class FoldParams:
    """Two simultaneous pick & places (both arms at once); the skill assigns arms to pairs. Or one
    pick & place carried on the fold's arc by one arm: ``arm``, or (None) the one that reaches
    better; ``arm`` is ignored for two pairs."""

    picks_px: tuple[tuple[float, float], ...]
    places_px: tuple[tuple[float, float], ...]
    arm: str | None = None


@dataclass(frozen=True)
class SkillResult:
    skill: str
    success: bool
    reason: str = ""  # for people; empty on success, e.g. "unreachable: ...", "no cloth grasped: ..."
    duration_s: float = 0.0  # backend-clock seconds from start to end
    caught_cloth: bool = False
    category: FailureCategory = FailureCategory.NONE  # for trees to branch on; NONE on success

    @property
    def arms_moved(self) -> bool:
        """Whether the robot moved (a refused plan takes no backend time): an action, not an attempt."""
        return self.duration_s > 0.0
