"""Chooses the perception objects: the geometric baselines by default, learned nets when their
weights are given (a missing weights file is a usage error, exit code 2)."""
from __future__ import annotations

from pathlib import Path

from kinematics.errors import ConfigError, MissingWeights
from trees.deps import PerceptionKit, default_perception


def _check(path: Path, what: str) -> None:
    if not Path(path).is_file():
        raise MissingWeights(f"{what} weights file {str(path)!r} does not exist (train the net first, "
                             f"or leave the option out to use the geometric baseline)")


def perception_for(keypoint_weights: Path | None, grasp_weights: Path | None) -> PerceptionKit:
    kit = default_perception()
    if keypoint_weights is None and grasp_weights is None:
        return kit
    if keypoint_weights is not None:
        _check(keypoint_weights, "keypoint detector")
        try:
            from perception.keypoints.learned import LearnedKeypointDetector
        except ImportError as e:
            raise ConfigError(f"a learned keypoint detector is not available in this build ({e})") from e
        kit = PerceptionKit(kit.masker, LearnedKeypointDetector.from_weights(keypoint_weights), kit.grasp_policy)
    if grasp_weights is not None:
        _check(grasp_weights, "grasp policy")
        try:
            from perception.grasping.learned import LearnedGraspPolicy
        except ImportError as e:
            raise ConfigError(f"a learned grasp policy is not available in this build ({e})") from e
        kit = PerceptionKit(kit.masker, kit.detector, LearnedGraspPolicy.from_weights(grasp_weights))
    return kit
