"""The Observe leaf: capture -> fabric mask -> coverage (Eq. 1) -> keypoints, onto the blackboard.

Perception is injected (a masker, a coverage estimator, a keypoint detector) so that the same tree
runs the geometric baselines, the learned nets, or scripted fakes in tests.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np
import py_trees
from py_trees.common import Access, Status

from kinematics.camera import RGBDFrame
from kinematics.errors import FabricFoldError
from perception.keypoints.base import KeypointDetector
from trees.config import check_fabric
from trees.keys import (FAILURE_REASON_KEY, OBS_COUNT_KEY, OBS_COVERAGE_KEY, OBS_FRAME_KEY, OBS_KEYPOINTS_KEY,
                        OBS_MASK_KEY)


class Masker(Protocol):
    def mask(self, frame: RGBDFrame) -> np.ndarray: ...


class CoverageModel(Protocol):
    def coverage(self, mask: np.ndarray) -> float: ...


class Observe(py_trees.behaviour.Behaviour):
    """One observation in one tick. FAILURE (with the reason on the blackboard) when perception
    rejects the frame. The backend, and the coverage estimator unless given here, arrive through
    ``setup(backend=..., coverage=...)``: Eq. 1's denominator belongs to the garment in the cell,
    not to the tree."""

    def __init__(self, name: str, fabric: str, masker: Masker, detector: KeypointDetector,
                 coverage: CoverageModel | None = None, camera: str = "overhead"):
        super().__init__(name=name)
        self.fabric = check_fabric(fabric)
        self.masker = masker
        self.coverage_model = coverage
        self.detector = detector
        self.camera = camera
        self.backend = None
        self.listener = None
        self.bb = self.attach_blackboard_client(name=name)
        for key in (OBS_FRAME_KEY, OBS_MASK_KEY, OBS_COVERAGE_KEY, OBS_KEYPOINTS_KEY, OBS_COUNT_KEY,
                    FAILURE_REASON_KEY):
            self.bb.register_key(key, access=Access.WRITE)

    def setup(self, **kwargs) -> None:
        if kwargs.get("backend") is None:
            raise FabricFoldError(f"{self.name}: setup() needs backend=<RobotBackend>")
        self.backend = kwargs["backend"]
        # Optional: called as listener(count, frame, mask, coverage, keypoints) after every
        # observation, so a reporter sees each one even when two happen within one tick.
        self.listener = kwargs.get("observation_listener")
        if self.coverage_model is None:
            if kwargs.get("coverage") is None:
                raise FabricFoldError(f"{self.name}: setup() needs coverage=<estimator with coverage(mask)>")
            self.coverage_model = kwargs["coverage"]

    def update(self) -> Status:
        if self.backend is None:
            raise FabricFoldError(f"{self.name}: ticked before setup(backend=...)")
        try:
            frame = self.backend.capture(self.camera)
            mask = np.asarray(self.masker.mask(frame), dtype=bool)
            coverage = float(self.coverage_model.coverage(mask))
            keypoints = self.detector.detect(frame, mask, self.fabric)
        except FabricFoldError as e:
            reason = f"{self.name}: {e}"
            self.bb.set(FAILURE_REASON_KEY, reason)
            self.feedback_message = reason
            return Status.FAILURE
        self.bb.set(OBS_FRAME_KEY, frame)
        self.bb.set(OBS_MASK_KEY, mask)
        self.bb.set(OBS_COVERAGE_KEY, coverage)
        self.bb.set(OBS_KEYPOINTS_KEY, keypoints)
        count = self.bb.get(OBS_COUNT_KEY) if self.bb.exists(OBS_COUNT_KEY) else 0
        self.bb.set(OBS_COUNT_KEY, count + 1)
        if self.listener is not None:
            self.listener(count + 1, frame, mask, coverage, keypoints)
        self.feedback_message = f"coverage {coverage:.3f}, keypoints {', '.join(keypoints.detected) or 'none'}"
        return Status.SUCCESS
