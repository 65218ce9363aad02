"""The unfold gate: coverage above S2 and the needed keypoints detected (the paper's Fig. 4)."""
from __future__ import annotations

import py_trees
from py_trees.common import Access, Status

from trees.keys import OBS_COVERAGE_KEY, OBS_KEYPOINTS_KEY


def is_unfolded(coverage: float, detected: tuple[str, ...], s2: float, needed: tuple[str, ...]) -> bool:
    return coverage > s2 and all(k in detected for k in needed)


class Unfolded(py_trees.behaviour.Behaviour):
    def __init__(self, name: str, s2: float, needed: tuple[str, ...]):
        super().__init__(name=name)
        self.s2 = s2
        self.needed = tuple(needed)
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(OBS_COVERAGE_KEY, access=Access.READ)
        self.bb.register_key(OBS_KEYPOINTS_KEY, access=Access.READ)

    def update(self) -> Status:
        if not (self.bb.exists(OBS_COVERAGE_KEY) and self.bb.exists(OBS_KEYPOINTS_KEY)):
            self.feedback_message = "no observation yet"
            return Status.FAILURE
        coverage = self.bb.get(OBS_COVERAGE_KEY)
        detected = self.bb.get(OBS_KEYPOINTS_KEY).detected
        missing = [k for k in self.needed if k not in detected]
        self.feedback_message = f"coverage {coverage:.3f} vs S2 {self.s2}" + (
            f", missing {', '.join(missing)}" if missing else "")
        return Status.SUCCESS if is_unfolded(coverage, detected, self.s2, self.needed) else Status.FAILURE
