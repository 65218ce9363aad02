"""The keypoint-detector interface and its result types.

Towel keypoints: ``corner1..corner4``, clockwise from the one nearest the image's top-left (the
paper's definition). T-shirt: left/right shoulder, sleeve cuff and waist corner, "left"/"right" as
the garment's own sides seen in the image the way the paper marks them (wearer's left = image right
when the shirt lies face-up with the neck toward the top of the image).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from kinematics.camera import RGBDFrame

KEYPOINT_NAMES: dict[str, tuple[str, ...]] = {
    "towel": ("corner1", "corner2", "corner3", "corner4"),
    "tshirt": ("left_shoulder", "right_shoulder", "left_sleeve", "right_sleeve", "left_waist", "right_waist"),
}


@dataclass(frozen=True)
class Keypoint:
    name: str
    uv_px: tuple[float, float]  # (column, row) in the full-resolution image
    confidence: float  # 0..1
    visible: bool  # the detector's answer to "is this keypoint detected?"


@dataclass(frozen=True)
class KeypointSet:
    fabric: str
    keypoints: tuple[Keypoint, ...]

    def get(self, name: str) -> Keypoint | None:
        """The keypoint if it was detected (visible), else None."""
        for k in self.keypoints:
            if k.name == name:
                return k if k.visible else None
        return None

    @property
    def detected(self) -> tuple[str, ...]:
        return tuple(k.name for k in self.keypoints if k.visible)

    def uv(self, name: str) -> np.ndarray | None:
        k = self.get(name)
        return None if k is None else np.asarray(k.uv_px, dtype=float)


class KeypointDetector(Protocol):
    name: str

    def detect(self, frame: RGBDFrame, mask: np.ndarray, fabric: str) -> KeypointSet: ...
