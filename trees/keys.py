"""Blackboard keys the trees, the policy leaves and the executive share.

The observation keys that skills read (frame, mask) and the skill result key come from
``skills.params`` so that there is exactly one spelling of each.
"""
from __future__ import annotations

from skills.params import OBS_FRAME_KEY, OBS_MASK_KEY, SKILL_RESULT_KEY

OBS_COVERAGE_KEY = "/observation/coverage"      # float, Eq. 1
OBS_KEYPOINTS_KEY = "/observation/keypoints"    # perception.keypoints.base.KeypointSet
OBS_COUNT_KEY = "/observation/count"            # int, incremented by every Observe
# perception.grasping.recentre.ViewCut of the latest observation, None when the cloth lies inside
# the view. Written by trees.observe.Observe beside /observation/frame_faults; spelled here because
# the unfold gate reads it too, and trees.observe imports trees.config, which imports trees.gate.
OBS_VIEW_CUT_KEY = "/observation/view_cut"

PRIMITIVE_KEY = "/unfold/primitive"             # trees.policy.PrimitiveChoice of the current action
CANDIDATES_KEY = "/unfold/candidates"           # tuple[GraspAction, ...], best first
CANDIDATE_INDEX_KEY = "/unfold/candidate_index"  # int, which candidate the next attempt uses
FALLBACK_KEY = "/unfold/fallback"               # bool, the last attempt failed: try the next-best candidate
SKIPPED_KEY = "/unfold/skipped"                 # int, candidates ChooseGrasps dropped as already refused
INVALID_KEY = "/unfold/invalid"                 # str, why the proposals ChooseGrasps dropped were invalid ("" if none)
REFUSED_KEY = "/unfold/refused"                 # tuple[(primitive, params)], refused since the cloth last moved

ACTIONS_KEY = "/episode/actions"                # int, executed actions so far (the paper's 20-action bound)
FAILURES_IN_ROW_KEY = "/episode/failures_in_row"  # int, consecutive failed attempts
FAILURE_REASON_KEY = "/episode/failure_reason"  # str, why the episode ended in FAILURE ("" otherwise)
ACTION_LOG_KEY = "/episode/action_log"          # tuple[trees.episode.ActionRecord, ...], every attempt
FOLDED_KEY = "/episode/folded"                  # bool, the whole fold sequence completed

ATTEMPT_KEY = "/attempt/current"                # trees.episode.AttemptSpec of the attempt being run

# One parameter key per skill leaf: trees write skills.params types here, the leaves read them.
PARAMS_KEYS = {
    "fling": "/skill/params/fling",
    "pick_place": "/skill/params/pick_place",
    "pick_drag": "/skill/params/pick_drag",
    "fold": "/skill/params/fold",
}
# The recentre's pick & place (trees.recentre) has a key of its own: the unfold's pick & place
# parameters stay what the unfold last chose.
RECENTRE_PARAMS_KEY = "/skill/params/recentre"

__all__ = [
    "OBS_FRAME_KEY", "OBS_MASK_KEY", "SKILL_RESULT_KEY", "OBS_COVERAGE_KEY", "OBS_KEYPOINTS_KEY",
    "OBS_COUNT_KEY", "OBS_VIEW_CUT_KEY", "PRIMITIVE_KEY", "CANDIDATES_KEY", "INVALID_KEY", "CANDIDATE_INDEX_KEY",
    "FALLBACK_KEY", "REFUSED_KEY",
    "SKIPPED_KEY", "ACTIONS_KEY", "FAILURES_IN_ROW_KEY", "FAILURE_REASON_KEY", "ACTION_LOG_KEY", "FOLDED_KEY",
    "ATTEMPT_KEY", "PARAMS_KEYS", "RECENTRE_PARAMS_KEY",
]
