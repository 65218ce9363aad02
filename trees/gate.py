"""The unfold gate: coverage above S2 and the needed keypoints detected (the paper's Fig. 4), and,
our addition, a higher coverage bar for fabrics the fold needs flatter (the towel, by default)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import py_trees
from py_trees.common import Access, Status

from kinematics.errors import ConfigError
from perception.keypoints.base import KEYPOINT_NAMES
from trees.keys import OBS_COVERAGE_KEY, OBS_KEYPOINTS_KEY


@dataclass(frozen=True)
class FlatGateConfig:
    """Per fabric, the coverage the gate also needs (``coverage >= min_coverage``) on top of the
    paper's ``coverage > S2``. An empty mapping is the paper's gate.

    The towel's 0.85: crumpled towels that left the unfold at 0.817 and 0.801 (S2 = 0.8) carried
    a corner turned under into the fold and failed the judge (seeds 1003, 1004, third session),
    while folds from a flat towel pass it 6/6."""

    min_coverage: dict[str, float] = field(default_factory=lambda: {"towel": 0.85})

    def __post_init__(self):
        unknown = set(self.min_coverage) - set(KEYPOINT_NAMES)
        if unknown:
            raise ConfigError(f"FlatGateConfig.min_coverage names unknown fabrics {sorted(unknown)}; "
                              f"known: {', '.join(KEYPOINT_NAMES)}")
        for fabric, v in self.min_coverage.items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 1):
                raise ConfigError(f"FlatGateConfig.min_coverage[{fabric!r}] must be in [0, 1], got {v!r}")

    def bar_for(self, fabric: str | None) -> float | None:
        return self.min_coverage.get(fabric) if fabric is not None else None


PAPER_GATE = FlatGateConfig(min_coverage={})


def is_unfolded(coverage: float, detected: tuple[str, ...], s2: float, needed: tuple[str, ...],
                min_coverage: float | None = None) -> bool:
    return (coverage > s2 and (min_coverage is None or coverage >= min_coverage)
            and all(k in detected for k in needed))


class Unfolded(py_trees.behaviour.Behaviour):
    def __init__(self, name: str, s2: float, needed: tuple[str, ...], flat: FlatGateConfig | None = None):
        super().__init__(name=name)
        self.s2 = s2
        self.needed = tuple(needed)
        self.flat = flat or FlatGateConfig()
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(OBS_COVERAGE_KEY, access=Access.READ)
        self.bb.register_key(OBS_KEYPOINTS_KEY, access=Access.READ)

    def update(self) -> Status:
        if not (self.bb.exists(OBS_COVERAGE_KEY) and self.bb.exists(OBS_KEYPOINTS_KEY)):
            self.feedback_message = "no observation yet"
            return Status.FAILURE
        coverage = self.bb.get(OBS_COVERAGE_KEY)
        keypoints = self.bb.get(OBS_KEYPOINTS_KEY)
        detected = keypoints.detected
        bar = self.flat.bar_for(getattr(keypoints, "fabric", None))
        missing = [k for k in self.needed if k not in detected]
        self.feedback_message = f"coverage {coverage:.3f} vs S2 {self.s2}" + (
            f" and flat bar {bar}" if bar is not None else "") + (
            f", missing {', '.join(missing)}" if missing else "")
        return Status.SUCCESS if is_unfolded(coverage, detected, self.s2, self.needed, bar) else Status.FAILURE
