"""The unfold loop (the paper's Fig. "Fabric unfolding") as a py_trees subtree.

    unfold                                  Sequence
      observe (initial)
      cloth in view (initial)               trees.recentre: carry a cloth the image border cuts back
                                            into view (with UnfoldConfig.recentre set)
      unfold until ready                    Selector, reactive: the gate is re-checked every tick
        unfolded? (coverage > S2, keypoints)
        unfold actions                      Repeat forever; fails when one action fails
          unfold action                     Sequence
            action budget                   fails: budget spent or 3 failures in a row (reason)
            grasp choice                    Selector
              next-best candidate left?     after a failed attempt: reuse the candidate list
              choose action                 Eq. 3/Eq. 4, then the grasp policy's candidates
            record unfold attempt           counts/logs; failure -> next-best candidate next time
                                            (a refused plan counts as a failure only when it
                                            was the choice's last candidate)
              unfold attempt                clear, use next candidate, run the chosen skill
            observe (after action)
            cloth in view (after action)    the same

While the latest observation is cut by the image border the gate stays shut: its coverage and
keypoints are only the visible part's, and an open gate would halt the carry bringing it back.
"""
from __future__ import annotations

import numpy as np
import py_trees

from trees.config import UnfoldConfig
from trees.deps import PerceptionKit, SkillLeaves
from trees.episode import BudgetGuard, ClearAttempt, RecordAttempt
from trees.gate import Unfolded
from trees.grasps import ChooseGrasps, FallbackCandidateLeft, IsPrimitive, UseCandidate
from trees.keys import PARAMS_KEYS
from trees.observe import Observe
from trees.policy import ChoosePrimitive
from trees.recentre import build_keep_in_view
from perception.grasping.base import PRIMITIVES

Seq = py_trees.composites.Sequence
Sel = py_trees.composites.Selector


def primitive_switch(name: str, leaves: SkillLeaves, primitives=PRIMITIVES) -> py_trees.behaviour.Behaviour:
    """Runs the skill of the chosen primitive; fails when that skill fails."""
    branches = [Seq(name=f"{p}?", memory=True, children=[
        IsPrimitive(name=f"chosen {p}?", primitive=p),
        leaves.for_primitive(p)(p, PARAMS_KEYS[p])]) for p in primitives]
    return Sel(name=name, memory=True, children=branches)


def build_unfold(fabric: str, leaves: SkillLeaves, perception: PerceptionKit, config: UnfoldConfig,
                 rng: np.random.Generator) -> py_trees.behaviour.Behaviour:
    def observe(name):
        return Observe(name=name, fabric=fabric, masker=perception.masker, detector=perception.detector)

    def observe_in_view(label):
        """Observe; then, with the recentre on, bring a cloth the view cuts back into it."""
        name = f"observe ({label})"
        if config.recentre is None:
            return observe(name)
        return Seq(name=f"{name} in view", memory=True, children=[
            observe(name),
            build_keep_in_view(label, leaves, observe, config.recentre, config.max_actions, config.max_failures_in_row,
                               validity_config=config.validity, params_config=config.candidate_params)])

    attempt = Seq(name="unfold attempt", memory=True, children=[
        ClearAttempt(name="clear attempt"),
        UseCandidate(name="use next candidate", params_config=config.candidate_params),
        primitive_switch("run chosen primitive", leaves)])
    action = Seq(name="unfold action", memory=True, children=[
        BudgetGuard(name="action budget", max_actions=config.max_actions,
                    max_failures_in_row=config.max_failures_in_row),
        Sel(name="grasp choice", memory=True, children=[
            FallbackCandidateLeft(name="next-best candidate left?"),
            Seq(name="choose action", memory=True, children=[
                ChoosePrimitive(name="choose primitive (Eq. 3/Eq. 4)", pairs=config.pairs_for(fabric), rng=rng,
                                config=config.policy, stall_escape=config.stall_escape,
                                body_in_place=config.body_in_place, restore=config.restore,
                                folded_edge=config.folded_edge),
                ChooseGrasps(name="grasp candidates", policy=perception.grasp_policy, k=config.grasp_candidates,
                             oversample=config.candidate_oversample, validity_config=config.validity,
                             fallbacks=config.fallbacks_for(config.policy.mode),
                             repeat_guard=config.repeat_guard, restore_config=config.restore,
                             folded_edge=config.folded_edge,
                             # only the multi policy may trade a fling for a pull
                             line_fling=config.line_fling if config.policy.mode == "multi" else None,
                             fabric=fabric)])]),
        RecordAttempt(name="record unfold attempt", child=attempt, swallow_failure=True, candidate_fallback=True),
        observe_in_view("after action")])
    return Seq(name="unfold", memory=True, children=[
        observe_in_view("initial"),
        Sel(name="unfold until ready", memory=False, children=[
            Unfolded(name=f"unfolded? (coverage > {config.policy.s2}, keypoints)", s2=config.policy.s2,
                     needed=config.keypoints_needed(fabric), flat=config.flat_gate,
                     in_view_required=config.recentre is not None,
                     # only the multi policy flings a strip open; the baselines keep the plain gate
                     folded_edge=config.folded_edge if config.policy.mode == "multi" else None),
            py_trees.decorators.Repeat(name="unfold actions", child=action, num_success=-1)])])
