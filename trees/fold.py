"""Fold sequences as py_trees subtrees: each step re-detects keypoints, plans from them and runs
one skill, retried (re-observing) up to ``max_failures_in_row`` times before the tree fails.

    fold sequence (<fabric>)                Sequence
      fold step (<label>)                   Retry
        try <label>                         Sequence
          budget before <label>             fails when the episode's action budget is spent
          observe before <label>
          recall keypoints before <label>   undetected keypoints the last folds left alone
          record <label>                    counts/logs the attempt, passes its status up
            plan and run <label>            clear, plan from keypoints, run the skill

Node names avoid ':' because Graphviz reads "a:b" as node a, port b.
"""
from __future__ import annotations

from dataclasses import replace

import py_trees
from py_trees.common import Access, Status

from kinematics.errors import FabricFoldError
from skills.params import FoldParams, PickPlaceParams
from trees.config import FoldPickConfig, KeypointRecallConfig, UnfoldConfig
from trees.deps import PerceptionKit, SkillLeaves
from trees.episode import AttemptSpec, BudgetGuard, ClearAttempt, RecordAttempt
from trees.fold_plans import FoldStep, picks_onto_cloth
from trees.recall import RecallKeypoints
from trees.keys import ACTION_LOG_KEY, ATTEMPT_KEY, FAILURE_REASON_KEY, OBS_KEYPOINTS_KEY, OBS_MASK_KEY, PARAMS_KEYS
from trees.observe import Observe

_RETRY_ARMS = ("left", "right")

Seq = py_trees.composites.Sequence


class PlanFoldStep(py_trees.behaviour.Behaviour):
    """Plans one fold step from the latest keypoints; FAILURE with the reason when they are missing."""

    def __init__(self, name: str, step: FoldStep, pick: FoldPickConfig | None = FoldPickConfig()):
        super().__init__(name=name)
        self.step = step
        self.pick = pick
        self.label = f"fold step: {step.label}"
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(OBS_KEYPOINTS_KEY, access=Access.READ)
        self.bb.register_key(OBS_MASK_KEY, access=Access.READ)
        self.bb.register_key(ACTION_LOG_KEY, access=Access.READ)
        for key in (PARAMS_KEYS[step.skill], ATTEMPT_KEY, FAILURE_REASON_KEY):
            self.bb.register_key(key, access=Access.WRITE)

    def _failed_tries(self) -> int:
        """How many times in a row this step has just failed (from the episode's action log)."""
        n = 0
        for rec in reversed(self.bb.get(ACTION_LOG_KEY) if self.bb.exists(ACTION_LOG_KEY) else ()):
            if rec.label != self.label or rec.success:
                break
            n += 1
        return n

    def update(self) -> Status:
        try:
            params = self.step.plan(self.bb.get(OBS_KEYPOINTS_KEY), self.bb.get(OBS_MASK_KEY))
        except FabricFoldError as e:
            self.bb.set(FAILURE_REASON_KEY, str(e))
            self.feedback_message = str(e)
            return Status.FAILURE
        tries = self._failed_tries()
        if self.pick is not None:
            inset = self.pick.insets_px[min(tries, len(self.pick.insets_px) - 1)]
            params = picks_onto_cloth(params, self.bb.get(OBS_MASK_KEY), inset, self.pick.radius_px)
        one_arm = isinstance(params, PickPlaceParams) or (isinstance(params, FoldParams) and len(params.picks_px) == 1)
        if one_arm and tries:
            # The first try lets the skill pick the arm; retries force each arm in turn, since a
            # one-arm step the chosen arm cannot plan may suit the other.
            params = replace(params, arm=_RETRY_ARMS[(tries - 1) % len(_RETRY_ARMS)])
        self.bb.set(PARAMS_KEYS[self.step.skill], params)
        self.bb.set(ATTEMPT_KEY, AttemptSpec("fold", self.step.skill, params, self.label))
        self.feedback_message = f"{self.step.skill}: {params}"
        return Status.SUCCESS


def build_fold_sequence(fabric: str, steps: tuple[FoldStep, ...], leaves: SkillLeaves, perception: PerceptionKit,
                        config: UnfoldConfig, recall: KeypointRecallConfig = KeypointRecallConfig(),
                        pick: FoldPickConfig | None = FoldPickConfig()) -> py_trees.behaviour.Behaviour:
    children = []
    for step in steps:
        label = step.label
        run = Seq(name=f"plan and run {label}", memory=True, children=[
            ClearAttempt(name=f"clear attempt ({label})"),
            PlanFoldStep(name=f"plan {label}", step=step, pick=pick),
            leaves.for_primitive(step.skill)(f"{step.skill} ({label})", PARAMS_KEYS[step.skill])])
        attempt = Seq(name=f"try {label}", memory=True, children=[
            # Only the budget here: the Retry above counts this step's failures in a row.
            BudgetGuard(name=f"budget before {label}", max_actions=config.max_actions, max_failures_in_row=10**9),
            Observe(name=f"observe before {label}", fabric=fabric, masker=perception.masker,
                    detector=perception.detector),
            RecallKeypoints(name=f"recall keypoints before {label}", config=recall),
            RecordAttempt(name=f"record {label}", child=run, swallow_failure=False)])
        children.append(py_trees.decorators.Retry(name=f"fold step ({label})", child=attempt,
                                                  num_failures=config.max_failures_in_row))
    return Seq(name=f"fold sequence ({fabric})", memory=True, children=children)
