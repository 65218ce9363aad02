"""Chooses the perception objects: the geometric baselines unless learned nets' weights are given
(a missing weights file is a usage error, exit code 2). The CLIs give the shipped keypoint UNet
unless asked for the heuristic (``keypoint_weights_option``)."""
from __future__ import annotations

from pathlib import Path

from kinematics.errors import ConfigError, FabricFoldError, MissingWeights
from trees.deps import PerceptionKit, default_perception


def _check(path: Path, what: str, baseline_hint: str) -> None:
    if not Path(path).is_file():
        raise MissingWeights(f"{what} weights file {str(path)!r} does not exist (train the net first, "
                             f"or {baseline_hint} to use the geometric baseline)")


def _load(loader, path: Path, what: str):
    """Calls a perception loader; a file it cannot read becomes one ConfigError line (the CLI's
    contract) instead of a deserialiser traceback."""
    try:
        return loader(path)
    except FabricFoldError:
        raise
    except Exception as e:  # noqa: BLE001 - torch/pickle raise many unrelated types for a bad file
        first = (str(e).strip().splitlines() or [""])[0][:160]
        raise ConfigError(f"could not load {what} weights {str(path)!r}: {type(e).__name__}: {first}") from e


def keypoint_weights_option(weights: Path | None, heuristic: bool) -> Path | None:
    """The CLIs' keypoint detector: the shipped UNet by default (it beats the geometric heuristic
    by an order of magnitude on held-out images; perception/weights/README.md), other ``weights``
    if given, None (the geometric heuristic) with ``heuristic``."""
    if heuristic:
        if weights is not None:
            raise ConfigError("--heuristic-keypoints and --keypoint-weights exclude each other")
        return None
    if weights is not None:
        return Path(weights)
    from perception.keypoints.unet import DEFAULT_WEIGHTS

    return DEFAULT_WEIGHTS


def perception_for(keypoint_weights: Path | None, grasp_weights: Path | None) -> PerceptionKit:
    kit = default_perception()
    if keypoint_weights is None and grasp_weights is None:
        return kit
    if keypoint_weights is not None:
        _check(keypoint_weights, "keypoint detector", "pass --heuristic-keypoints")
        try:
            from perception.keypoints.learned import LearnedKeypointDetector
        except ImportError as e:
            raise ConfigError(f"a learned keypoint detector is not available in this build ({e})") from e
        kit = PerceptionKit(kit.masker, _load(LearnedKeypointDetector.from_weights, keypoint_weights,
                                                 "keypoint detector"), kit.grasp_policy)
    if grasp_weights is not None:
        _check(grasp_weights, "grasp policy", "leave --grasp-weights out")
        try:
            from perception.grasping.learned import ValueMapPolicy
        except ImportError as e:
            raise ConfigError(f"a learned grasp policy is not available in this build ({e})") from e
        kit = PerceptionKit(kit.masker, kit.detector,
                            _load(ValueMapPolicy.from_weights, grasp_weights, "grasp policy"))
    return kit
