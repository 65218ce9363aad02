"""Automatic fold-success judge for the dry-run (issue: evaluation harness).

The paper asked five human judges. Here a fold is compared with the *ideal* folded configuration of
the same garment: its flat mesh folded (reflected) along the fold heuristic's own fold lines. The
comparison is in the table plane after the best rigid 2D alignment (rotation + translation, no
mirroring), because a fold executed a few centimetres off-centre or rotated on the table is still a
good fold. Folding a half onto the other from either side is equally correct, so every admissible
choice of fold direction is tried and the best one kept.

Success = mean node distance <= ``max_mean_distance_m`` AND top-down area within
``area_tolerance`` of the ideal folded area. The 3 cm default is one mesh edge of the default
garments (2.5-3 cm) and about 10 % of the folded towel's short side: a fold whose layers are
misplaced by more than that shows a visible overhang.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from kinematics.errors import ConfigError


@dataclass(frozen=True)
class FoldLine:
    """A fold in the table plane: nodes on the ``side`` (+1/-1) of the directed line through
    ``point_m`` with direction ``direction`` are reflected across it."""

    point_m: tuple[float, float]
    direction: tuple[float, float]
    side: int = 1


@dataclass(frozen=True)
class FoldVerdict:
    success: bool
    mean_distance_m: float
    area_m2: float
    ideal_area_m2: float
    area_ratio: float
    reason: str = ""


@dataclass(frozen=True)
class FoldJudgeConfig:
    max_mean_distance_m: float = 0.03
    area_tolerance: float = 0.10


def _signed_side(xy: np.ndarray, line: FoldLine) -> np.ndarray:
    p = np.asarray(line.point_m, float)
    d = np.asarray(line.direction, float)
    d = d / np.linalg.norm(d)
    rel = xy - p
    return d[0] * rel[:, 1] - d[1] * rel[:, 0]


def apply_fold(xy: np.ndarray, line: FoldLine) -> np.ndarray:
    """Reflect the nodes on ``line.side`` across the line (a perfect, zero-thickness fold)."""
    p = np.asarray(line.point_m, float)
    d = np.asarray(line.direction, float)
    d = d / np.linalg.norm(d)
    out = xy.copy()
    sel = _signed_side(xy, line) * line.side > 0
    rel = xy[sel] - p
    along = rel @ d
    out[sel] = p + 2 * along[:, None] * d - rel
    return out


def towel_fold_lines(flat_xy: np.ndarray, kp: Mapping[str, int]) -> list[list[FoldLine]]:
    """Fold in half, then in half again: every admissible ideal.

    The second fold either crosses the first (a quarter) or runs parallel to it (a strip folded in
    half twice along the same axis: what the two-arm heuristic does when only the edge whose corners
    lie one on each arm's side is reachable). Each fold may carry either half onto the other.
    """
    c = {k: flat_xy[i] for k, i in kp.items()}
    centre = np.mean([c["corner1"], c["corner2"], c["corner3"], c["corner4"]], axis=0)
    axis_a = c["corner2"] - c["corner1"]
    axis_b = c["corner4"] - c["corner1"]
    variants = []
    for first_line, first_normal in ((axis_a, axis_b), (axis_b, axis_a)):
        n = first_normal / np.linalg.norm(first_normal)
        for s1, s2 in itertools.product((1, -1), (1, -1)):
            first = FoldLine(tuple(centre), tuple(first_line), s1)
            # Quarter: the second line is perpendicular through the centre.
            variants.append([first, FoldLine(tuple(centre), tuple(first_normal), s2)])
            # Strip: parallel, through the middle of the remaining half (a quarter of the way across
            # the towel, whose extent across the first line is |first_normal|), on the side
            # opposite the carried one (-s1).
            offset = -s1 * _side_sign(first_line, n) * np.linalg.norm(first_normal) / 4
            variants.append([first, FoldLine(tuple(centre + offset * n), tuple(first_line), s2)])
    return variants


def _side_sign(direction: np.ndarray, normal: np.ndarray) -> float:
    """+1 when ``normal`` points to the +side of a line with ``direction`` (see _signed_side)."""
    d = direction / np.linalg.norm(direction)
    return float(np.sign(d[0] * normal[1] - d[1] * normal[0]))


def tshirt_fold_lines(flat_xy: np.ndarray, kp: Mapping[str, int]) -> list[list[FoldLine]]:
    """Sleeves onto the body (each a reflection mapping the cuff onto the heuristic's target on the
    shoulder -> inner-hem ray), then the shoulders onto the waist."""
    c = {k: flat_xy[i] for k, i in kp.items()}
    hem_mid = (c["left_waist"] + c["right_waist"]) / 2
    folds = []
    for side in ("left", "right"):
        s, cuff = c[f"{side}_shoulder"], c[f"{side}_sleeve"]
        inner = 0.9 * hem_mid + 0.1 * c[f"{side}_waist"]
        ray = (inner - s) / np.linalg.norm(inner - s)
        target = s + np.linalg.norm(cuff - s) * ray
        # The perpendicular bisector of cuff -> target passes through the shoulder (equal lengths).
        n = target - cuff
        direction = np.array([-n[1], n[0]])
        sign = 1 if _signed_side(cuff[None], FoldLine(tuple(s), tuple(direction)))[0] > 0 else -1
        folds.append(FoldLine(tuple(s), tuple(direction), sign))
    shoulders = (c["left_shoulder"] + c["right_shoulder"]) / 2
    line_pt = hem_mid + 0.575 * (shoulders - hem_mid)  # midway between pick (0.95) and place (0.2)
    across = c["right_waist"] - c["left_waist"]
    sign = 1 if _signed_side(shoulders[None], FoldLine(tuple(line_pt), tuple(across)))[0] > 0 else -1
    folds.append(FoldLine(tuple(line_pt), tuple(across), sign))
    return [folds]


def ideal_folded_xy(flat_xy: np.ndarray, folds: list[FoldLine]) -> np.ndarray:
    xy = np.asarray(flat_xy, float)[:, :2].copy()
    for f in folds:
        xy = apply_fold(xy, f)
    return xy


def rigid_align_2d(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Best rotation + translation (no reflection) of ``source`` onto ``target`` (Kabsch)."""
    ms, mt = source.mean(axis=0), target.mean(axis=0)
    h = (source - ms).T @ (target - mt)
    u, _, vt = np.linalg.svd(h)
    dsign = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, dsign]) @ u.T
    return (source - ms) @ r.T + mt


def judge_fold(nodes_m: np.ndarray, flat_nodes_m: np.ndarray, triangles: np.ndarray,
               keypoints: Mapping[str, int], kind: str,
               area_fn: Callable[[np.ndarray, np.ndarray], float],
               config: FoldJudgeConfig = FoldJudgeConfig()) -> FoldVerdict:
    """``area_fn(nodes_m (N, 3), triangles)`` returns the top-down union area (m^2) of a mesh, e.g.
    ``sim.coverage.covered_area_m2``."""
    nodes = np.asarray(nodes_m, float)
    if nodes.shape != np.asarray(flat_nodes_m).shape:
        raise ConfigError(f"node arrays differ in shape: {nodes.shape} vs {np.asarray(flat_nodes_m).shape}")
    if not np.all(np.isfinite(nodes)):
        raise ConfigError("cloth node positions contain NaN/inf; the simulation diverged")
    lines = {"towel": towel_fold_lines, "tshirt": tshirt_fold_lines}
    if kind not in lines:
        raise ConfigError(f"unknown garment kind {kind!r}; known: {sorted(lines)}")
    flat_xy = np.asarray(flat_nodes_m, float)[:, :2]
    cur = nodes[:, :2]
    best = None
    for folds in lines[kind](flat_xy, keypoints):
        ideal = ideal_folded_xy(flat_xy, folds)
        d = float(np.linalg.norm(rigid_align_2d(cur, ideal) - ideal, axis=1).mean())
        if best is None or d < best[0]:
            best = (d, ideal)
    dist, ideal = best
    lift = lambda xy: np.column_stack([xy, np.zeros(len(xy))])  # noqa: E731
    area, ideal_area = float(area_fn(nodes, triangles)), float(area_fn(lift(ideal), triangles))
    ratio = area / ideal_area
    ok_d = dist <= config.max_mean_distance_m
    ok_a = abs(ratio - 1) <= config.area_tolerance
    reason = "" if ok_d and ok_a else "; ".join(
        r for r, bad in ((f"mean node distance {dist * 100:.1f} cm > {config.max_mean_distance_m * 100:.1f} cm",
                          not ok_d),
                         (f"area {ratio:.2f} x ideal (tolerance {config.area_tolerance:.0%})", not ok_a)) if bad)
    return FoldVerdict(ok_d and ok_a, dist, area, ideal_area, ratio, reason)
