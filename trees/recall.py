"""Keypoints remembered across fold steps.

Each fold step re-detects keypoints, but a partly folded garment is not what the detectors were
made for: on the dry-run T-shirt, after the first sleeve fold the heuristic detector found none
of the keypoints the second sleeve needs (shoulder, cuff and waist corners of the untouched side,
all still where they were). A keypoint missing now is therefore taken from the previous step's
set when nothing since has been picked near it and the current mask still has cloth under it
(or, when a fold nearby dragged it a little, at the nearest cloth pixel within a small radius);
a fresh detection wins unless it lies farther than ``snap_radius_px`` from a remembered keypoint no
pick came near (the detector confusing a partly folded garment: the remembered one is kept). A
towel with three corners known gets its fourth from the parallelogram. The recalled names go on
the blackboard and into the trace.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import py_trees
from py_trees.common import Access, Status

from perception.grasping.towel_corners import complete_from_outline
from perception.keypoints.base import Keypoint, KeypointSet
from perception.keypoints.ordering import missing_towel_corner
from skills.params import FoldParams, PickPlaceParams
from trees.config import KeypointRecallConfig
from trees.keys import ACTION_LOG_KEY, OBS_KEYPOINTS_KEY, OBS_MASK_KEY

RECALL_MEMORY_KEY = "/fold/keypoint_memory"  # trees.recall.RecallMemory
RECALLED_KEY = "/fold/recalled_keypoints"  # tuple[str, ...] recalled for the current fold step


@dataclass(frozen=True)
class RecallMemory:
    keypoints: KeypointSet
    log_length: int  # len(action log) when stored: later executed attempts may have moved cloth


def picked_pixels(params) -> list[tuple[float, float]]:
    """The grasp pixels of a fold-phase skill's parameters (where it moved the cloth from)."""
    if isinstance(params, PickPlaceParams):
        return [tuple(params.pick_px)]
    if isinstance(params, FoldParams):
        return [tuple(p) for p in params.picks_px]
    return []


def _cloth_near(mask: np.ndarray, uv: np.ndarray, radius_px: float) -> np.ndarray | None:
    """The cloth pixel (u, v) nearest to ``uv`` within ``radius_px``, or None."""
    c, r, k = int(round(uv[0])), int(round(uv[1])), int(np.ceil(radius_px))
    r0, c0 = max(r - k, 0), max(c - k, 0)
    rows, cols = np.nonzero(mask[r0: r + k + 1, c0: c + k + 1])
    if not len(rows):
        return None
    pts = np.stack([cols + c0, rows + r0], axis=1).astype(float)
    d = np.linalg.norm(pts - uv, axis=1)
    i = int(np.argmin(d))
    return pts[i] if d[i] <= radius_px else None


def recall(fresh: KeypointSet, remembered: KeypointSet | None, mask: np.ndarray,
           moved_px: list[tuple[float, float]], config: KeypointRecallConfig) -> tuple[KeypointSet, tuple[str, ...]]:
    """``fresh`` with its undetected keypoints filled from ``remembered`` where still valid."""
    if not config.enabled or remembered is None or remembered.fabric != fresh.fabric:
        return fresh, ()
    moved = np.asarray(moved_px, dtype=float).reshape(-1, 2)
    out, recalled = [], []
    for kp in fresh.keypoints:
        old = remembered.get(kp.name)
        if old is None or not old.visible:
            out.append(kp)
            continue
        uv = np.asarray(old.uv_px, dtype=float)
        near_pick = len(moved) and float(np.min(np.linalg.norm(moved - uv, axis=1))) < config.moved_radius_px
        if near_pick:
            out.append(kp)
            continue
        if kp.visible:
            # A fold drags a keypoint it did not pick at most snap_radius_px; a detection farther
            # from where it was is the detector confusing the partly folded garment (flat
            # T-shirt, seed 2, after both sleeves: "right_shoulder" found at the hem corner,
            # 240 px from the shoulder no fold had touched, "left_shoulder" on the other one).
            if float(np.linalg.norm(np.asarray(kp.uv_px, dtype=float) - uv)) <= config.snap_radius_px:
                out.append(kp)
                continue
        name = f"{kp.name} (kept)" if kp.visible else kp.name
        if _cloth_near(mask, uv, config.on_cloth_window_px) is not None:
            out.append(Keypoint(kp.name, old.uv_px, old.confidence, True))
            recalled.append(name)
            continue
        # Dragged a little by a fold nearby (a shoulder when its sleeve goes over): the cloth's
        # nearest edge pixel is where that corner went.
        snapped = _cloth_near(mask, uv, config.snap_radius_px)
        if snapped is None:
            out.append(kp)
            continue
        out.append(Keypoint(kp.name, (float(snapped[0]), float(snapped[1])), 0.5 * old.confidence, True))
        recalled.append(name)
    return replace(fresh, keypoints=tuple(out)), tuple(recalled)


def complete_towel_corner(keypoints: KeypointSet, mask: np.ndarray, config: KeypointRecallConfig
                          ) -> tuple[KeypointSet, tuple[str, ...]]:
    """A folded towel is still a rectangle: with three corners known the fourth is the
    parallelogram's, moved onto the nearest cloth within ``snap_radius_px`` (none there: left out).
    Half-folded towels are not what the detectors saw in training; on the mild towel, seed 1, the
    second fold stopped for want of one corner the other three placed."""
    lost = missing_towel_corner(keypoints)
    if lost is None:
        return keypoints, ()
    missing, guess = lost
    spot = _cloth_near(mask, guess, config.snap_radius_px)
    if spot is None:
        return keypoints, ()
    conf = 0.5 * min(k.confidence for k in keypoints.keypoints if k.visible)
    out = tuple(Keypoint(k.name, (float(spot[0]), float(spot[1])), conf, True) if k.name == missing else k
                for k in keypoints.keypoints)
    return replace(keypoints, keypoints=out), (f"{missing} (completed)",)


class RecallKeypoints(py_trees.behaviour.Behaviour):
    """After a fold step's Observe: fill undetected keypoints from the last step's set (``recall``)."""

    def __init__(self, name: str, config: KeypointRecallConfig = KeypointRecallConfig()):
        super().__init__(name=name)
        self.config = config
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(OBS_KEYPOINTS_KEY, access=Access.WRITE)
        self.bb.register_key(OBS_MASK_KEY, access=Access.READ)
        self.bb.register_key(ACTION_LOG_KEY, access=Access.READ)
        self.bb.register_key(RECALL_MEMORY_KEY, access=Access.WRITE)
        self.bb.register_key(RECALLED_KEY, access=Access.WRITE)

    def update(self) -> Status:
        fresh = self.bb.get(OBS_KEYPOINTS_KEY)
        log = tuple(self.bb.get(ACTION_LOG_KEY)) if self.bb.exists(ACTION_LOG_KEY) else ()
        memory = self.bb.get(RECALL_MEMORY_KEY) if self.bb.exists(RECALL_MEMORY_KEY) else None
        if memory is not None and memory.log_length > len(log):
            memory = None  # from an earlier episode: its log was reset
        merged, recalled = fresh, ()
        if memory is not None:
            since = [r for r in log[memory.log_length:] if r.executed]
            # Unfold actions since then move the cloth anywhere: nothing remembered is trusted.
            if not any(r.phase != "fold" for r in since):
                moved = [p for r in since for p in picked_pixels(r.params)]
                merged, recalled = recall(fresh, memory.keypoints, self.bb.get(OBS_MASK_KEY), moved, self.config)
        if self.config.enabled:
            merged, completed = complete_towel_corner(merged, self.bb.get(OBS_MASK_KEY), self.config)
            recalled = recalled + completed
            if self.config.outline_rectangularity is not None:
                merged, outlined = complete_from_outline(merged, self.bb.get(OBS_MASK_KEY),
                                                         self.config.outline_rectangularity,
                                                         self.config.outline_agree_px)
                recalled = recalled + tuple(f"{n} (outline)" for n in outlined)
        self.bb.set(OBS_KEYPOINTS_KEY, merged)
        self.bb.set(RECALLED_KEY, recalled)
        self.bb.set(RECALL_MEMORY_KEY, RecallMemory(merged, len(log)))
        self.feedback_message = f"recalled {', '.join(recalled)}" if recalled else "nothing recalled"
        return Status.SUCCESS
