"""``LearnedKeypointDetector``: the name the executive loads a trained keypoint net by.

It is the UNet detector (``unet.py``); ``from_weights`` is the constructor ``executive/weights.py``
calls with the ``--keypoint-weights`` path.
"""
from __future__ import annotations

from pathlib import Path

from perception.keypoints.unet import UNetKeypointDetector


class LearnedKeypointDetector(UNetKeypointDetector):
    @classmethod
    def from_weights(cls, weights_path: Path | str, **kwargs) -> "LearnedKeypointDetector":
        return cls(Path(weights_path), **kwargs)
