"""Pair-level action validity (the peers' "validity masks", applied to whole actions).

A grasp policy proposes actions in image space and does not know the robot. Before a candidate
reaches a skill, this module resolves it the way the skill will (same mask-extreme rule, same
deprojection, same arm assignment from skills.geometry) and checks what the skill's planner would
otherwise refuse late or fail on:

- fling / pick & drag: both grasp pixels on the cloth, each grasp point inside its assigned arm's
  top-down reach ring (with a margin), the two points at least ``min_separation_m`` apart;
- pick & place: the pick on the cloth, pick and place both inside one arm's reach ring.

Only the arm base positions are needed, so the check is pure geometry (no IK): it is a cheap,
conservative pre-filter, not a replacement for the skills' own planning.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from kinematics.errors import ConfigError, FabricFoldError
from perception.grasping.base import GraspAction
from skills.backend import ARMS
from skills.geometry import GraspGeometryConfig, assign_arms, grasp_point_m, line_grasp_pixels, place_point_m
from skills.params import LineGraspParams


@dataclass(frozen=True)
class ActionValidityConfig:
    # Kinova Gen3 user guide / URDF: top-down reach at table height is a ring ~0.20-0.72 m around each base
    # (inner limit from J4, outer from full stretch).
    reach_inner_m: float = 0.20
    reach_outer_m: float = 0.72
    # Away from both ring edges: IK near full stretch or folded J4 converges poorly, and the grasp
    # approach starts above the point, which needs a little more than the point itself.
    reach_margin_m: float = 0.03
    # Kinova Gen3 user guide / URDF: with the +-90 deg wrist constraint the fingers and camera housings face
    # fixed ways and two grasps need ~0.15-0.2 m between them (0.09 m bare, 0.12 m with 2 cm margin).
    min_separation_m: float = 0.17
    place_height_m: float = 0.05  # pick & place releases ~5 cm above the table (as FlingBot's and Cloth Funnels' do)
    geometry: GraspGeometryConfig = field(default_factory=GraspGeometryConfig)

    def __post_init__(self):
        for name in ("reach_inner_m", "reach_outer_m", "min_separation_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"ActionValidityConfig.{name} must be a finite number >= 0, got {v!r}")
        if not (math.isfinite(self.reach_margin_m) and self.reach_margin_m >= 0):
            raise ConfigError(f"ActionValidityConfig.reach_margin_m must be >= 0, got {self.reach_margin_m!r}")
        if self.reach_inner_m + self.reach_margin_m >= self.reach_outer_m - self.reach_margin_m:
            raise ConfigError(f"reach ring [{self.reach_inner_m}, {self.reach_outer_m}] m with margin "
                              f"{self.reach_margin_m} m is empty")


@dataclass(frozen=True)
class ValidityVerdict:
    valid: bool
    reason: str = ""  # why not, for logs; empty when valid


class ActionValidity:
    """Checks image-space actions against the two arms' reach and clearance."""

    def __init__(self, base_positions_m: dict[str, np.ndarray], config: ActionValidityConfig | None = None):
        self.config = config or ActionValidityConfig()
        missing = [a for a in ARMS if a not in base_positions_m]
        if missing:
            raise ConfigError(f"ActionValidity needs base positions for {list(ARMS)}, missing {missing}")
        self.bases_m = {}
        for arm in ARMS:
            p = np.asarray(base_positions_m[arm], dtype=float).reshape(-1)
            if p.shape != (3,) or not np.all(np.isfinite(p)):
                raise ConfigError(f"base position of the {arm} arm must be 3 finite numbers, got {p}")
            self.bases_m[arm] = p

    @classmethod
    def from_dual_arm(cls, dual_arm, config: ActionValidityConfig | None = None) -> "ActionValidity":
        return cls({arm: dual_arm.base_pose(arm).position_m for arm in ARMS}, config)

    # ---- helpers ----
    def _ring_miss(self, arm: str, point_m: np.ndarray, what: str) -> str | None:
        cfg = self.config
        r = float(np.linalg.norm(point_m[:2] - self.bases_m[arm][:2]))
        lo, hi = cfg.reach_inner_m + cfg.reach_margin_m, cfg.reach_outer_m - cfg.reach_margin_m
        if lo <= r <= hi:
            return None
        return (f"{what} {np.round(point_m, 3).tolist()} is {r:.3f} m from the {arm} base "
                f"(reach {lo:.2f}-{hi:.2f} m)")

    @staticmethod
    def _on_cloth(mask: np.ndarray, px: np.ndarray) -> bool:
        u, v = int(round(float(px[0]))), int(round(float(px[1])))
        h, w = mask.shape
        return 0 <= u < w and 0 <= v < h and bool(mask[v, u])

    # ---- the check ----
    def check(self, frame, mask: np.ndarray, action: GraspAction) -> ValidityVerdict:
        """Valid, or not with the first reason found. Never raises for a bad candidate."""
        mask = np.asarray(mask, dtype=bool)
        try:
            if action.primitive == "pick_place":
                return self._check_pick_place(frame, mask, action)
            return self._check_line(frame, mask, action)
        except FabricFoldError as e:
            return ValidityVerdict(False, f"{action.primitive}: {e}")

    def _check_line(self, frame, mask, action: GraspAction) -> ValidityVerdict:
        cfg = self.config
        params = LineGraspParams(center_px=tuple(map(float, action.center_px)), angle_rad=float(action.angle_rad),
                                 width_px=None if action.width_px is None else float(action.width_px),
                                 wrist_rad=float(action.wrist_rad))
        pixels = line_grasp_pixels(params, mask, cfg.geometry)
        target = None if action.target_px is None else np.asarray(action.target_px, dtype=float)
        for px in pixels:
            if not self._on_cloth(mask, px):
                return ValidityVerdict(False, f"{action.primitive}: grasp pixel {np.round(px, 1).tolist()} is off "
                                              f"the cloth")
        points = np.stack([grasp_point_m(frame, px, cfg.geometry) for px in pixels])
        which = assign_arms(points, self.bases_m)
        for arm, i in which.items():
            miss = self._ring_miss(arm, points[i], f"{action.primitive}: {arm} grasp")
            if miss:
                return ValidityVerdict(False, miss)
        if target is not None:  # the dragged (second) grasp's arm must also reach where it goes
            arm = next(a for a, i in which.items() if i == 1)
            miss = self._ring_miss(arm, place_point_m(frame, target, 0.0), f"{action.primitive}: drag target")
            if miss:
                return ValidityVerdict(False, miss)
        gap = float(np.linalg.norm(points[0, :2] - points[1, :2]))
        if gap < cfg.min_separation_m:
            return ValidityVerdict(False, f"{action.primitive}: grasp points {gap:.3f} m apart "
                                          f"(< {cfg.min_separation_m} m arm clearance)")
        return ValidityVerdict(True)

    def _check_pick_place(self, frame, mask, action: GraspAction) -> ValidityVerdict:
        if action.width_px is None or not math.isfinite(action.width_px):
            return ValidityVerdict(False, "pick_place: no place distance (width_px)")
        pick_px = np.asarray(action.center_px, dtype=float)
        place_px = pick_px + action.width_px * np.array([math.cos(action.angle_rad), math.sin(action.angle_rad)])
        if not self._on_cloth(mask, pick_px):
            return ValidityVerdict(False, f"pick_place: pick pixel {np.round(pick_px, 1).tolist()} is off the cloth")
        if action.pair_px is not None:
            return self._check_two_arm_pick_place(frame, mask, pick_px, place_px, np.asarray(action.pair_px, float))
        pick_m = grasp_point_m(frame, pick_px, self.config.geometry)
        place_m = place_point_m(frame, place_px, self.config.place_height_m)
        misses = []
        for arm in ARMS:
            miss = (self._ring_miss(arm, pick_m, f"pick_place: pick") or
                    self._ring_miss(arm, place_m, f"pick_place: place"))
            if miss is None:
                return ValidityVerdict(True)
            misses.append(miss)
        return ValidityVerdict(False, "; ".join(misses))

    def _check_two_arm_pick_place(self, frame, mask, pick_px, place_px, pick2_px) -> ValidityVerdict:
        """Both picks on the cloth, each arm reaching its pick and place (arms assigned to picks as
        the skill assigns them), and the picks far enough apart for the two grippers."""
        cfg = self.config
        if not self._on_cloth(mask, pick2_px):
            return ValidityVerdict(False, f"pick_place: second pick pixel {np.round(pick2_px, 1).tolist()} is off "
                                          f"the cloth")
        place2_px = pick2_px + (place_px - pick_px)
        picks = np.stack([grasp_point_m(frame, p, cfg.geometry) for p in (pick_px, pick2_px)])
        places = np.stack([place_point_m(frame, p, cfg.place_height_m) for p in (place_px, place2_px)])
        for arm, i in assign_arms(picks, self.bases_m).items():
            miss = (self._ring_miss(arm, picks[i], f"pick_place: {arm} pick") or
                    self._ring_miss(arm, places[i], f"pick_place: {arm} place"))
            if miss:
                return ValidityVerdict(False, miss)
        gap = float(min(np.linalg.norm(picks[0, :2] - picks[1, :2]), np.linalg.norm(places[0, :2] - places[1, :2])))
        if gap < cfg.min_separation_m:
            return ValidityVerdict(False, f"pick_place: the two picks {gap:.3f} m apart "
                                          f"(< {cfg.min_separation_m} m arm clearance)")
        return ValidityVerdict(True)


def filter_valid(validity: ActionValidity | None, frame, mask, actions, k: int) -> tuple[list, list[str]]:
    """The first ``k`` valid actions (best-first order kept) and the reasons the rejected ones failed."""
    if validity is None:
        return list(actions)[:k], []
    kept, reasons = [], []
    for a in actions:
        if len(kept) >= k:
            break
        verdict = validity.check(frame, mask, a)
        if verdict.valid:
            kept.append(a)
        else:
            reasons.append(verdict.reason)
    return kept, reasons
