"""Bringing a cloth that lies partly out of the overhead camera's view back into it, as a py_trees
subtree run after an observation (``trees.unfold``).

    cloth in view (<label>)                 Selector
      in view? (<label>)                    the latest observation's mask is not cut by the image border
      bring into view (<label>)             UntilInView: again while still cut, at most max_recentres
        recentre (<label>)                  Sequence
          recentre budget (<label>)         the episode's action budget and failures in a row
          clear recentre attempt (<label>)
          plan recentre (<label>)           fails naming the fault: nothing graspable or within reach
          record recentre (<label>)         counts/logs the carry (phase "recentre"); a failed one goes on
            recentre pick_place (<label>)   the pick & place skill, on its own parameter key
          observe (after recentre, <label>)

``Observe`` writes the cut (``/observation/view_cut``); ``perception.grasping.recentre`` plans the
carry from the mask, and ``trees.validity`` keeps the candidates the arms can execute. When the
cloth cannot be brought back (no candidate left, the tries spent, the carry failing), the subtree
fails with a reason that starts "cloth out of view", and the episode ends as any failed tree does:
nothing is left held or moving (a skill leaf that fails opens the grippers and stops the arms).
"""
from __future__ import annotations

from typing import Callable

import py_trees
from py_trees.common import Access, Status

from perception.grasping.recentre import RecentreConfig, plan_recentre
from trees.deps import SkillLeaves
from trees.episode import AttemptSpec, BudgetGuard, ClearAttempt, RecordAttempt
from trees.grasps import CandidateParamsConfig, to_skill_params
from trees.keys import (ACTION_LOG_KEY, ATTEMPT_KEY, FAILURE_REASON_KEY, OBS_FRAME_KEY, OBS_MASK_KEY,
                        OBS_VIEW_CUT_KEY, RECENTRE_PARAMS_KEY)
from trees.validity import ActionValidity, ActionValidityConfig, filter_valid

RECENTRE_PHASE = "recentre"  # ActionRecord.phase of a carry: not an unfold action for the unfold's own rules

Seq = py_trees.composites.Sequence
Sel = py_trees.composites.Selector


def _cut(bb):
    return bb.get(OBS_VIEW_CUT_KEY) if bb.exists(OBS_VIEW_CUT_KEY) else None


class InView(py_trees.behaviour.Behaviour):
    """SUCCESS when the latest observation's mask is not cut by the image border."""

    def __init__(self, name: str):
        super().__init__(name=name)
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(OBS_VIEW_CUT_KEY, access=Access.READ)

    def update(self) -> Status:
        cut = _cut(self.bb)
        self.feedback_message = "in view" if cut is None else f"cloth out of view: {cut.reason}"
        return Status.SUCCESS if cut is None else Status.FAILURE


class PlanRecentre(py_trees.behaviour.Behaviour):
    """The carry for the latest observation's cut: the first candidate the arms can execute that was
    not refused since the robot last moved goes to ``RECENTRE_PARAMS_KEY``, with its attempt spec.
    FAILURE, naming the fault, when none is left. ``validity`` filters the candidates; when None and
    ``validity_config`` is given it is built in ``setup`` from the ``dual_arm`` the skills get."""

    def __init__(self, name: str, config: RecentreConfig, validity: ActionValidity | None = None,
                 validity_config: ActionValidityConfig | None = None,
                 params_config: CandidateParamsConfig | None = None):
        super().__init__(name=name)
        self.config = config
        self.validity = validity
        self.validity_config = validity_config
        # A carry is a low pick & place (the unfold's 0.05 m lift): the trailing cloth slides after it.
        self.params_config = params_config or CandidateParamsConfig()
        self.bb = self.attach_blackboard_client(name=name)
        for key in (OBS_FRAME_KEY, OBS_MASK_KEY, OBS_VIEW_CUT_KEY, ACTION_LOG_KEY):
            self.bb.register_key(key, access=Access.READ)
        for key in (RECENTRE_PARAMS_KEY, ATTEMPT_KEY, FAILURE_REASON_KEY):
            self.bb.register_key(key, access=Access.WRITE)

    def setup(self, **kwargs) -> None:
        if self.validity is None and self.validity_config is not None and kwargs.get("dual_arm") is not None:
            self.validity = ActionValidity.from_dual_arm(kwargs["dual_arm"], self.validity_config)

    def _refused(self) -> set:
        """Recentre parameters the skill refused since the robot last moved: the scene has not
        changed, so they would be refused again."""
        log = self.bb.get(ACTION_LOG_KEY) if self.bb.exists(ACTION_LOG_KEY) else ()
        out = set()
        for r in reversed(log):
            if r.executed:
                break
            if r.phase == RECENTRE_PHASE:
                out.add(r.params)
        return out

    def update(self) -> Status:
        cut = _cut(self.bb)
        if cut is None:
            return self._failed("plan recentre: the latest observation is not cut by the view; nothing to carry")
        frame, mask = self.bb.get(OBS_FRAME_KEY), self.bb.get(OBS_MASK_KEY)
        plan = plan_recentre(mask, cut, self.config)
        if not plan.candidates:
            return self._failed(f"cloth out of view: {cut.reason}; no recentre: {plan.reason}")
        refused = self._refused()
        untried = [a for a in plan.candidates if to_skill_params(a, self.params_config) not in refused]
        valid, invalid = filter_valid(self.validity, frame, mask, untried, len(untried))
        if not valid:
            why = (f"{len(plan.candidates)} proposed, {len(plan.candidates) - len(untried)} refused since the robot "
                   f"last moved, {len(invalid)} invalid" + (f"; first: {invalid[0]}" if invalid else ""))
            return self._failed(f"cloth out of view: {cut.reason}; no recentre pick & place the arms can "
                                f"execute ({why})")
        action = valid[0]
        params = to_skill_params(action, self.params_config)
        du, dv = plan.shift_px
        index = plan.candidates.index(action) + 1
        label = (f"recentre {index}/{len(plan.candidates)}: carry ({du:+.0f}, {dv:+.0f}) px from the "
                 f"{' and '.join(cut.sides)} border{'s' if len(cut.sides) > 1 else ''}"
                 + (" with both arms" if action.pair_px is not None else ""))
        self.bb.set(RECENTRE_PARAMS_KEY, params)
        self.bb.set(ATTEMPT_KEY, AttemptSpec(RECENTRE_PHASE, "pick_place", params, label))
        self.feedback_message = label
        return Status.SUCCESS

    def _failed(self, reason: str) -> Status:
        self.bb.set(FAILURE_REASON_KEY, reason)
        self.feedback_message = reason
        return Status.FAILURE


class UntilInView(py_trees.decorators.Decorator):
    """Runs its child (one recentre, ending with an observation) again while the new observation is
    still cut, at most ``max_recentres`` times. SUCCESS once the cloth lies in view; FAILURE when
    the tries are spent or the child fails, with a reason that names the fault."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, max_recentres: int):
        super().__init__(name=name, child=child)
        self.max_recentres = max_recentres
        self.tries = 0
        self._first_cut = None  # the cut that started this, for the reason
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(OBS_VIEW_CUT_KEY, access=Access.READ)
        self.bb.register_key(FAILURE_REASON_KEY, access=Access.WRITE)

    def initialise(self) -> None:
        self.tries = 0
        self._first_cut = _cut(self.bb)

    def update(self) -> Status:
        status = self.decorated.status
        if status == Status.RUNNING:
            return Status.RUNNING
        if status == Status.FAILURE:
            reason = self.bb.get(FAILURE_REASON_KEY) if self.bb.exists(FAILURE_REASON_KEY) else ""
            if not reason.startswith("cloth out of view"):
                cut = self._first_cut
                reason = (f"cloth out of view{f', {cut.reason}' if cut is not None else ''}; the recentre "
                          f"failed: {reason or 'no reason given'}")
                self.bb.set(FAILURE_REASON_KEY, reason)
            self.feedback_message = reason
            return Status.FAILURE
        self.tries += 1
        cut = _cut(self.bb)
        if cut is None:
            self.feedback_message = f"in view after {self.tries} recentre{'s' if self.tries > 1 else ''}"
            return Status.SUCCESS
        if self.tries >= self.max_recentres:
            reason = (f"cloth out of view: still {cut.reason} after {self.tries} recentre"
                      f"{'s' if self.tries > 1 else ''} (RecentreConfig.max_recentres {self.max_recentres})")
            self.bb.set(FAILURE_REASON_KEY, reason)
            self.feedback_message = reason
            return Status.FAILURE
        self.feedback_message = f"still {cut.reason} after {self.tries} recentre{'s' if self.tries > 1 else ''}"
        return Status.RUNNING


def build_keep_in_view(label: str, leaves: SkillLeaves, observe: Callable[[str], py_trees.behaviour.Behaviour],
                       config: RecentreConfig, max_actions: int, max_failures_in_row: int,
                       validity_config: ActionValidityConfig | None = None,
                       params_config: CandidateParamsConfig | None = None) -> py_trees.behaviour.Behaviour:
    """The subtree in the module docstring; ``observe(name)`` builds its Observe leaf."""
    recentre = Seq(name=f"recentre ({label})", memory=True, children=[
        BudgetGuard(name=f"recentre budget ({label})", max_actions=max_actions,
                    max_failures_in_row=max_failures_in_row),
        ClearAttempt(name=f"clear recentre attempt ({label})"),
        PlanRecentre(name=f"plan recentre ({label})", config=config, validity_config=validity_config,
                     params_config=params_config),
        RecordAttempt(name=f"record recentre ({label})", swallow_failure=True,
                      child=leaves.for_primitive("pick_place")(f"recentre pick_place ({label})", RECENTRE_PARAMS_KEY)),
        observe(f"observe (after recentre, {label})")])
    return Sel(name=f"cloth in view ({label})", memory=True, children=[
        InView(name=f"in view? ({label})"),
        UntilInView(name=f"bring into view ({label})", child=recentre, max_recentres=config.max_recentres)])


__all__ = ["RECENTRE_PHASE", "InView", "PlanRecentre", "UntilInView", "build_keep_in_view"]
