"""What a tree factory is built from: the skill leaf classes and the perception objects.

Both are injected; the defaults import the real implementations lazily (skills and perception are
written in parallel and heavy to import), so building a tree with fakes never touches them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import py_trees

from perception.grasping.base import GraspPolicy
from perception.keypoints.base import KeypointDetector

# A skill leaf constructor: (name, params_key) -> a behaviour that reads the key, runs, and writes
# skills.params.SkillResult to /skill/result (skills.fling.Fling etc.).
LeafFactory = Callable[[str, str], py_trees.behaviour.Behaviour]


@dataclass(frozen=True)
class SkillLeaves:
    fling: LeafFactory
    pick_place: LeafFactory
    pick_drag: LeafFactory
    fold: LeafFactory

    def for_primitive(self, primitive: str) -> LeafFactory:
        return getattr(self, primitive)


@dataclass(frozen=True)
class PerceptionKit:
    """The masker (``mask(frame)``), keypoint detector and grasp policy the trees call. The coverage
    estimator is not here: it needs the garment's flat reference and arrives through
    ``tree.setup(coverage=...)`` (see trees.observe.Observe)."""

    masker: object
    detector: KeypointDetector
    grasp_policy: GraspPolicy


def default_skill_leaves() -> SkillLeaves:
    from skills.fling import Fling
    from skills.fold import Fold
    from skills.pick_drag import PickDrag
    from skills.pick_place import PickPlace

    return SkillLeaves(fling=Fling, pick_place=PickPlace, pick_drag=PickDrag, fold=Fold)


def default_perception() -> PerceptionKit:
    """The honest geometric baselines (mask heuristic keypoints, mask-extreme grasps)."""
    from perception.grasping.geometric import GeometricGraspPolicy
    from perception.keypoints.heuristic import HeuristicKeypointDetector
    from perception.mask import FabricMasker

    return PerceptionKit(masker=FabricMasker(), detector=HeuristicKeypointDetector(),
                         grasp_policy=GeometricGraspPolicy())
