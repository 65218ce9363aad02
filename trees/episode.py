"""Episode bookkeeping shared by the unfold loop and the fold sequences: the action budget, the
failures-in-a-row limit, and the per-action log the executive prints and plots.

An *attempt* is one run of a skill leaf. It is an *action* (and counts toward the paper's
20-action bound) when the robot moved, i.e. the backend clock advanced during the skill; a plan the
skill refused before moving (unreachable, clearance) is logged but not counted.

A *failure* is an executed attempt whose skill failed, or an attempt that could not start (no
grasp candidate left, fold keypoints missing); three in a row end the episode. In the unfold loop
every failed attempt the robot did not move for falls back to the next-best candidate of the same
choice (an executed failure moved the cloth, so the loop observes and chooses again); a refused plan only
counts as a failure when it was the choice's last candidate (the whole choice was unreachable), and
is remembered until the robot next moves, because the unchanged scene would refuse it again.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import py_trees
from py_trees.common import Access, Status

from skills.errors import FailureCategory

from trees.keys import (ACTION_LOG_KEY, ACTIONS_KEY, ATTEMPT_KEY, CANDIDATE_INDEX_KEY, CANDIDATES_KEY,
                        FAILURE_REASON_KEY, FAILURES_IN_ROW_KEY, FALLBACK_KEY, REFUSED_KEY,
                        FOLDED_KEY, OBS_COUNT_KEY, OBS_COVERAGE_KEY, SKILL_RESULT_KEY)


@dataclass(frozen=True)
class AttemptSpec:
    """What the next skill run will do: written by the leaf that prepares the skill's parameters."""

    phase: str  # "unfold" or "fold"
    primitive: str  # skill name: fling, pick_place, pick_drag, fold
    params: Any  # the skills.params dataclass written to the skill's parameter key
    label: str = ""  # e.g. "candidate 2/5" or "fold step: left sleeve"
    source: str = ""  # who proposed it: "restore" (perception.grasping.restore) or "" (the grasp policy)


@dataclass(frozen=True)
class ActionRecord:
    index: int  # 1-based attempt number within the episode
    executed: bool  # the robot moved (counts toward the action budget)
    phase: str
    primitive: str
    params: Any
    label: str
    coverage_before: float | None
    observation_index: int  # /observation/count when the attempt ended: the "before" observation
    success: bool
    reason: str
    duration_s: float  # backend-clock seconds the skill took
    time_s: float  # backend clock when the record was made
    source: str = ""  # AttemptSpec.source
    category: FailureCategory = FailureCategory.NONE  # the skill's typed outcome (SkillResult.category)


def _get(bb, key, default):
    return bb.get(key) if bb.exists(key) else default


class InitEpisode(py_trees.behaviour.Behaviour):
    """Resets the episode counters so a tree can be run again from a clean blackboard state."""

    def __init__(self, name: str):
        super().__init__(name=name)
        self.bb = self.attach_blackboard_client(name=name)
        for key in (ACTIONS_KEY, FAILURES_IN_ROW_KEY, FAILURE_REASON_KEY, ACTION_LOG_KEY, FOLDED_KEY,
                    ATTEMPT_KEY, SKILL_RESULT_KEY, FALLBACK_KEY, REFUSED_KEY):
            self.bb.register_key(key, access=Access.WRITE)

    def update(self) -> Status:
        self.bb.set(ACTIONS_KEY, 0)
        self.bb.set(FAILURES_IN_ROW_KEY, 0)
        self.bb.set(FAILURE_REASON_KEY, "")
        self.bb.set(ACTION_LOG_KEY, ())
        self.bb.set(FOLDED_KEY, False)
        self.bb.set(FALLBACK_KEY, False)
        self.bb.set(REFUSED_KEY, ())
        self.bb.set(ATTEMPT_KEY, None)
        self.bb.set(SKILL_RESULT_KEY, None)
        return Status.SUCCESS


class BudgetGuard(py_trees.behaviour.Behaviour):
    """FAILURE (and the episode's reason) once the action budget is spent or too many attempts
    failed in a row, or at once after a backend failure; SUCCESS otherwise."""

    def __init__(self, name: str, max_actions: int, max_failures_in_row: int):
        super().__init__(name=name)
        self.max_actions = max_actions
        self.max_failures_in_row = max_failures_in_row
        self.bb = self.attach_blackboard_client(name=name)
        for key in (ACTIONS_KEY, FAILURES_IN_ROW_KEY, OBS_COVERAGE_KEY, ACTION_LOG_KEY):
            self.bb.register_key(key, access=Access.READ)
        self.bb.register_key(FAILURE_REASON_KEY, access=Access.WRITE)

    def update(self) -> Status:
        actions = _get(self.bb, ACTIONS_KEY, 0)
        in_row = _get(self.bb, FAILURES_IN_ROW_KEY, 0)
        last = _get(self.bb, FAILURE_REASON_KEY, "") if in_row else ""
        log = _get(self.bb, ACTION_LOG_KEY, ())
        if in_row and log and log[-1].category == FailureCategory.BACKEND:
            # A broken robot or simulator is not retried (dry-run: two more flings were "attempted"
            # on a T-shirt that had already fallen through the table).
            reason = f"the backend failed; the episode stops (last: {last})"
        elif in_row >= self.max_failures_in_row:
            reason = f"{in_row} failed attempts in a row (last: {last})"
        elif actions >= self.max_actions:
            cov = _get(self.bb, OBS_COVERAGE_KEY, None)
            reason = f"action budget spent: {actions} of {self.max_actions} actions" + (
                f", coverage {cov:.3f}" if cov is not None else "")
        else:
            self.feedback_message = f"{actions}/{self.max_actions} actions, {in_row} failures in a row"
            return Status.SUCCESS
        self.bb.set(FAILURE_REASON_KEY, reason)
        self.feedback_message = reason
        return Status.FAILURE


class ClearAttempt(py_trees.behaviour.Behaviour):
    """Forgets the previous attempt and skill result, so that RecordAttempt can tell whether the
    coming attempt actually ran a skill."""

    def __init__(self, name: str):
        super().__init__(name=name)
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(ATTEMPT_KEY, access=Access.WRITE)
        self.bb.register_key(SKILL_RESULT_KEY, access=Access.WRITE)

    def update(self) -> Status:
        self.bb.set(ATTEMPT_KEY, None)
        self.bb.set(SKILL_RESULT_KEY, None)
        return Status.SUCCESS


class RecordAttempt(py_trees.decorators.Decorator):
    """Around one attempt (prepare parameters + run the skill): counts it, logs an ActionRecord and
    updates the failures-in-a-row count. ``swallow_failure=True`` reports SUCCESS after a failed
    attempt so the surrounding loop goes on (the BudgetGuard decides when to stop); otherwise the
    child's status passes through (for a Retry above it)."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, swallow_failure: bool,
                 candidate_fallback: bool = False):
        super().__init__(name=name, child=child)
        self.swallow_failure = swallow_failure
        self.candidate_fallback = candidate_fallback
        self.backend = None
        self.bb = self.attach_blackboard_client(name=name)
        for key in (ATTEMPT_KEY, SKILL_RESULT_KEY, OBS_COVERAGE_KEY, OBS_COUNT_KEY, CANDIDATES_KEY,
                    CANDIDATE_INDEX_KEY):
            self.bb.register_key(key, access=Access.READ)
        for key in (ACTIONS_KEY, FAILURES_IN_ROW_KEY, FAILURE_REASON_KEY, ACTION_LOG_KEY, FALLBACK_KEY,
                    REFUSED_KEY):
            self.bb.register_key(key, access=Access.WRITE)

    def setup(self, **kwargs) -> None:
        self.backend = kwargs.get("backend")

    def _now(self) -> float:
        return float(self.backend.time_s()) if self.backend is not None else 0.0

    def update(self) -> Status:
        status = self.decorated.status
        if status == Status.RUNNING:
            return Status.RUNNING
        attempt = _get(self.bb, ATTEMPT_KEY, None)
        result = _get(self.bb, SKILL_RESULT_KEY, None)
        ran = attempt is not None and result is not None
        success = status == Status.SUCCESS and (not ran or bool(result.success))
        executed = ran and result.arms_moved
        if ran:
            reason = "" if success else (result.reason or f"{attempt.primitive} failed")
            self._log(attempt, result, success, executed, reason)
        else:
            reason = "" if success else (_get(self.bb, FAILURE_REASON_KEY, "") or "the attempt could not start")
        if success:
            self.bb.set(FAILURES_IN_ROW_KEY, 0)
            self.bb.set(FALLBACK_KEY, False)
            self.feedback_message = "attempt succeeded"
            return Status.SUCCESS
        left = self._candidates_left() if self.candidate_fallback else 0
        # The candidates were chosen on the observation before this attempt: once the robot has
        # moved the cloth they are stale (crumpled T-shirt seed 0: a missed grasp dragged the
        # shirt, then three old candidates were refused as off the cloth or out of reach).
        self.bb.set(FALLBACK_KEY, left > 0 and not executed)
        if not (ran and not executed and left > 0):
            self.bb.set(FAILURES_IN_ROW_KEY, _get(self.bb, FAILURES_IN_ROW_KEY, 0) + 1)
        self.bb.set(FAILURE_REASON_KEY, reason)
        self.feedback_message = f"attempt failed: {reason}"
        return Status.SUCCESS if self.swallow_failure else Status.FAILURE

    def _log(self, attempt: AttemptSpec, result, success: bool, executed: bool, reason: str) -> None:
        if executed:
            self.bb.set(ACTIONS_KEY, _get(self.bb, ACTIONS_KEY, 0) + 1)
        if self.candidate_fallback:
            refused = _get(self.bb, REFUSED_KEY, ()) + ((attempt.primitive, attempt.params),)
            self.bb.set(REFUSED_KEY, () if executed else refused)
        log = _get(self.bb, ACTION_LOG_KEY, ())
        record = ActionRecord(index=len(log) + 1, executed=executed, phase=attempt.phase,
                              primitive=attempt.primitive, params=attempt.params, label=attempt.label,
                              coverage_before=_get(self.bb, OBS_COVERAGE_KEY, None),
                              observation_index=_get(self.bb, OBS_COUNT_KEY, 0), success=success,
                              reason=reason, duration_s=float(result.duration_s), time_s=self._now(),
                              source=attempt.source, category=FailureCategory(result.category))
        self.bb.set(ACTION_LOG_KEY, log + (record,))

    def _candidates_left(self) -> int:
        if not (self.bb.exists(CANDIDATES_KEY) and self.bb.exists(CANDIDATE_INDEX_KEY)):
            return 0
        return len(self.bb.get(CANDIDATES_KEY)) - self.bb.get(CANDIDATE_INDEX_KEY)


class MarkFolded(py_trees.behaviour.Behaviour):
    def __init__(self, name: str):
        super().__init__(name=name)
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(FOLDED_KEY, access=Access.WRITE)

    def update(self) -> Status:
        self.bb.set(FOLDED_KEY, True)
        return Status.SUCCESS
