"""Fold sequences as py_trees subtrees: each step re-detects keypoints, plans from them and runs
one skill, retried (re-observing) up to ``max_failures_in_row`` times before the tree fails.

    fold sequence (<fabric>)                Sequence
      fold step (<label>)                   Retry
        try <label>                         Sequence
          budget before <label>             fails when the episode's action budget is spent
          observe before <label>
          record <label>                    counts/logs the attempt, passes its status up
            plan and run <label>            clear, plan from keypoints, run the skill

Node names avoid ':' because Graphviz reads "a:b" as node a, port b.
"""
from __future__ import annotations

import py_trees
from py_trees.common import Access, Status

from kinematics.errors import FabricFoldError
from trees.config import UnfoldConfig
from trees.deps import PerceptionKit, SkillLeaves
from trees.episode import AttemptSpec, BudgetGuard, ClearAttempt, RecordAttempt
from trees.fold_plans import FoldStep
from trees.keys import ATTEMPT_KEY, FAILURE_REASON_KEY, OBS_KEYPOINTS_KEY, PARAMS_KEYS
from trees.observe import Observe

Seq = py_trees.composites.Sequence


class PlanFoldStep(py_trees.behaviour.Behaviour):
    """Plans one fold step from the latest keypoints; FAILURE with the reason when they are missing."""

    def __init__(self, name: str, step: FoldStep):
        super().__init__(name=name)
        self.step = step
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(OBS_KEYPOINTS_KEY, access=Access.READ)
        for key in (PARAMS_KEYS[step.skill], ATTEMPT_KEY, FAILURE_REASON_KEY):
            self.bb.register_key(key, access=Access.WRITE)

    def update(self) -> Status:
        try:
            params = self.step.plan(self.bb.get(OBS_KEYPOINTS_KEY))
        except FabricFoldError as e:
            self.bb.set(FAILURE_REASON_KEY, str(e))
            self.feedback_message = str(e)
            return Status.FAILURE
        self.bb.set(PARAMS_KEYS[self.step.skill], params)
        self.bb.set(ATTEMPT_KEY, AttemptSpec("fold", self.step.skill, params, f"fold step: {self.step.label}"))
        self.feedback_message = f"{self.step.skill}: {params}"
        return Status.SUCCESS


def build_fold_sequence(fabric: str, steps: tuple[FoldStep, ...], leaves: SkillLeaves, perception: PerceptionKit,
                        config: UnfoldConfig) -> py_trees.behaviour.Behaviour:
    children = []
    for step in steps:
        label = step.label
        run = Seq(name=f"plan and run {label}", memory=True, children=[
            ClearAttempt(name=f"clear attempt ({label})"),
            PlanFoldStep(name=f"plan {label}", step=step),
            leaves.for_primitive(step.skill)(f"{step.skill} ({label})", PARAMS_KEYS[step.skill])])
        attempt = Seq(name=f"try {label}", memory=True, children=[
            # Only the budget here: the Retry above counts this step's failures in a row.
            BudgetGuard(name=f"budget before {label}", max_actions=config.max_actions, max_failures_in_row=10**9),
            Observe(name=f"observe before {label}", fabric=fabric, masker=perception.masker,
                    detector=perception.detector),
            RecordAttempt(name=f"record {label}", child=run, swallow_failure=False)])
        children.append(py_trees.decorators.Retry(name=f"fold step ({label})", child=attempt,
                                                  num_failures=config.max_failures_in_row))
    return Seq(name=f"fold sequence ({fabric})", memory=True, children=children)
