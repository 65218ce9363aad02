"""The grasp-policy interface: (C, theta, omega, phi) candidates per primitive, best first."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from kinematics.camera import RGBDFrame
from perception.keypoints.base import KeypointSet

PRIMITIVES = ("fling", "pick_place", "pick_drag")


@dataclass(frozen=True)
class GraspAction:
    """The paper's action parameters P = (C, theta, omega, phi) in image space.

    fling / pick_drag: two grasp pixels on the line through ``center_px`` at ``angle_rad`` (image
    frame, from the +u axis toward +v), ``width_px`` apart; ``width_px=None`` means "at the cloth
    mask's extremes on that line" (DextAIRity).
    pick_place: pick at ``center_px``, place at ``center_px + width_px * (cos, sin)(angle_rad)``.
    ``wrist_rad`` is phi, the end-effector rotation about the base y axis.
    ``target_px`` (pick_drag only): drag the second grasp to this pixel instead of away from the
    mask centre (a part carried back to its registered place, ``perception.grasping.restore``).
    ``lift_m`` (pick_place only): how high the part is carried, when the candidate knows better
    than the caller's default (a flap turned back over its fold rises with its width).
    ``pair_px`` (pick_place only): a second pick, carried by the same offset by the other arm at
    the same time (both ends of one edge pulled out together, ``GeometricGraspPolicy``).
    """

    primitive: str
    center_px: tuple[float, float]
    angle_rad: float
    width_px: float | None
    wrist_rad: float = 0.0
    value: float = 0.0  # the policy's score (higher is better)
    target_px: tuple[float, float] | None = None
    lift_m: float | None = None  # pick_place only: carry this high (None: the caller's default)
    source: str = ""  # who proposed it, when not the grasp policy itself (e.g. "restore")
    pair_px: tuple[float, float] | None = None  # pick_place only: the other arm's pick, same offset

    def __post_init__(self):
        if self.primitive not in PRIMITIVES:
            raise ValueError(f"unknown primitive {self.primitive!r}; known: {PRIMITIVES}")
        if self.lift_m is not None and self.primitive != "pick_place":
            raise ValueError(f"lift_m is a pick_place parameter, not {self.primitive}'s")
        if self.pair_px is not None and self.primitive != "pick_place":
            raise ValueError(f"pair_px is a pick_place parameter, not {self.primitive}'s")
        if self.target_px is not None and self.primitive != "pick_drag":
            raise ValueError(f"target_px is a pick_drag parameter, not {self.primitive}'s")


def is_centre_line_fling(action: GraspAction) -> bool:
    """A fling held at the mask's extremes on a line through its centre (``width_px`` None,
    DextAIRity's rule): no garment edge is known, so the cloth may be held by any two points."""
    return action.primitive == "fling" and action.width_px is None


class GraspPolicy(Protocol):
    name: str

    def candidates(self, frame: RGBDFrame, mask: np.ndarray, primitive: str,
                   keypoints: KeypointSet | None = None, k: int = 5) -> list[GraspAction]:
        """Up to ``k`` valid actions for ``primitive``, best first (empty list: none valid)."""
