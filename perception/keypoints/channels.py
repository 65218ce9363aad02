"""The keypoint net's output channels: the towel's 4 corners, then the T-shirt's 6 keypoints."""
from __future__ import annotations

from kinematics.errors import PerceptionError
from perception.keypoints.base import KEYPOINT_NAMES

ALL_KEYPOINTS: tuple[tuple[str, str], ...] = tuple((f, n) for f in ("towel", "tshirt") for n in KEYPOINT_NAMES[f])


def channels_of(fabric: str) -> list[int]:
    if fabric not in KEYPOINT_NAMES:
        raise PerceptionError(f"unknown fabric {fabric!r}; known: {tuple(KEYPOINT_NAMES)}")
    return [i for i, (f, _) in enumerate(ALL_KEYPOINTS) if f == fabric]
