"""Fold geometry from keypoints (pure functions, image pixels).

The overhead camera looks straight down at the table, so image pixels are an affine image of the
table plane and the peer heuristics' interpolations can be done on pixels directly.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import cv2
import numpy as np

from kinematics.errors import PerceptionError
from perception.grasping.towel_corners import outline_corners
from perception.keypoints.base import KeypointSet
from perception.keypoints.heuristic import HeuristicKeypointDetector
from skills.params import FoldParams, PickPlaceParams
from trees.config import TowelFoldConfig, TshirtFoldConfig


class FoldPlanError(PerceptionError):
    """The keypoints a fold step needs were not detected (or are degenerate)."""


def _need(keypoints: KeypointSet, names: tuple[str, ...], step: str) -> dict[str, np.ndarray]:
    missing = [n for n in names if keypoints.get(n) is None]
    if missing:
        raise FoldPlanError(f"fold step {step!r} needs keypoints {', '.join(missing)}, not detected "
                            f"(detected: {', '.join(keypoints.detected) or 'none'})")
    return {n: keypoints.uv(n) for n in names}


def _px(p: np.ndarray) -> tuple[float, float]:
    return (float(p[0]), float(p[1]))


def tshirt_sleeve(keypoints: KeypointSet, side: str, config: TshirtFoldConfig) -> PickPlaceParams:
    """Sleeve cuff onto the body: placed on the ray from the same-side shoulder toward a point just
    inside the hem's same side, at the sleeve's own length from the shoulder."""
    other = "right" if side == "left" else "left"
    k = _need(keypoints, (f"{side}_shoulder", f"{side}_sleeve", f"{side}_waist", f"{other}_waist"),
              f"{side} sleeve")
    shoulder, sleeve = k[f"{side}_shoulder"], k[f"{side}_sleeve"]
    hem_mid = (k["left_waist"] + k["right_waist"]) / 2
    aim = config.hem_mix * hem_mid + (1 - config.hem_mix) * k[f"{side}_waist"]
    direction = aim - shoulder
    norm = float(np.linalg.norm(direction))
    if norm < 1e-6:
        raise FoldPlanError(f"{side} shoulder coincides with the hem; cannot aim the {side} sleeve fold")
    place = shoulder + float(np.linalg.norm(sleeve - shoulder)) * direction / norm
    return PickPlaceParams(pick_px=_px(sleeve), place_px=_px(place), lift_m=config.sleeve_lift_m)


def tshirt_sleeve_fold(keypoints: KeypointSet, side: str, config: TshirtFoldConfig) -> FoldParams:
    """``tshirt_sleeve``'s pick and place as a one-arm fold: the cuff carried on the fold's arc over
    the shoulder instead of pick & place's straight carry at ``sleeve_lift_m``."""
    p = tshirt_sleeve(keypoints, side, config)
    return FoldParams(picks_px=(p.pick_px,), places_px=(p.place_px,))


def tshirt_shoulders_to_waist(keypoints: KeypointSet, config: TshirtFoldConfig) -> FoldParams:
    """Both arms: pick near each shoulder, place just above the same-side hem corner."""
    k = _need(keypoints, ("left_shoulder", "right_shoulder", "left_waist", "right_waist"), "shoulders to waist")
    picks, places = [], []
    for side in ("left", "right"):
        hem, shoulder = k[f"{side}_waist"], k[f"{side}_shoulder"]
        picks.append(_px(hem + config.shoulder_pick_fraction * (shoulder - hem)))
        places.append(_px(hem + config.shoulder_place_fraction * (shoulder - hem)))
    return FoldParams(picks_px=tuple(picks), places_px=tuple(places))


def towel_half(keypoints: KeypointSet, config: TowelFoldConfig) -> FoldParams:
    """Fold in half: the two corners of one edge go onto the opposite edge's corners (which edge:
    ``config.orientation``), each onto its own (``carry="corners"``) or both by one vector, the
    two corner-to-corner vectors' mean direction at the longer one's length (``"longer"``), so that
    the grippers keep their spacing and the held edge its direction.

    Corners are clockwise from the top-left: c1 top-left, c2 top-right, c3 bottom-right, c4
    bottom-left (perception.keypoints.base)."""
    k = _need(keypoints, ("corner1", "corner2", "corner3", "corner4"), "towel half")
    c1, c2, c3, c4 = (k[f"corner{i}"] for i in range(1, 5))
    top_edge = (np.linalg.norm(c2 - c1) + np.linalg.norm(c3 - c4)) / 2
    side_edge = (np.linalg.norm(c4 - c1) + np.linalg.norm(c3 - c2)) / 2
    if min(top_edge, side_edge) < 1.0:
        raise FoldPlanError(f"towel corners are degenerate (edges {top_edge:.1f} px, {side_edge:.1f} px)")
    left_onto_right = ((c1, c2), (c4, c3))
    top_onto_bottom = ((c1, c4), (c2, c3))
    if config.orientation == "longer_side":
        pairs = left_onto_right if top_edge >= side_edge else top_onto_bottom
    else:
        # The pair of picks farther apart along u gives each arm its own side.
        spread_top = abs(c1[0] - c2[0])
        spread_left = abs(c1[0] - c4[0])
        pairs = top_onto_bottom if spread_top >= spread_left else left_onto_right
    carried = [b - a for a, b in pairs]
    if config.carry == "longer":
        # The outline's corners of a towel that is not quite a rectangle (a strip folded back along
        # part of an edge cuts a corner short) carried each onto its own opposite corner skew the
        # fold line, and the layer lands twisted across the one under it. Both go the same way, as
        # far as the longer side: the towel's own extent where the strip shortens the other.
        mean = sum(carried) / 2
        reach = max(float(np.linalg.norm(v)) for v in carried)
        carried = [mean / max(float(np.linalg.norm(mean)), 1e-9) * reach] * 2
    f = config.place_fraction
    return FoldParams(picks_px=tuple(_px(a) for a, _ in pairs),
                      places_px=tuple(_px(a + f * v) for (a, _), v in zip(pairs, carried)))


def towel_outline_corners(mask: np.ndarray) -> KeypointSet:
    """The four corners of the cloth's outline (the largest quadrilateral in its convex hull), named
    by the paper's corner rule. After a fold in half the towel's own corners lie stacked on two
    corners of the folded rectangle and the other two are the ends of the fold line, which no
    corner detector names (the keypoint UNet with the depth channel finds the stacked corners, as
    it should: crumpled towel, seed 1000, its second fold picked two corners and placed them 5 px
    away), so the next fold is planned on the rectangle the mask outlines. Where the quadrilateral
    fit leaves a corner out (an evaluation towel folded once from 0.930 came out with three, and its
    second fold failed for want of corner2), the mask's minimum-area rectangle gives all four."""
    found = HeuristicKeypointDetector().detect(None, mask, "towel")
    if len(found.detected) == 4:
        return found
    return outline_corners(np.asarray(mask, dtype=bool), min_rectangularity=0.0) or found


def _onto_cloth(inside_px: np.ndarray, p: tuple[float, float], radius_px: float) -> tuple[float, float] | None:
    """The pixel nearest ``p`` among ``inside_px`` (N, 2 as u, v) within ``radius_px``; ``p``
    itself when it is one of them; None when none lies that close."""
    if not len(inside_px):
        return None
    d = np.linalg.norm(inside_px - np.asarray(p, float), axis=1)
    i = int(np.argmin(d))
    if d[i] > radius_px:
        return None
    return p if d[i] < 0.5 else (float(inside_px[i, 0]), float(inside_px[i, 1]))


def picks_onto_cloth(params, mask: np.ndarray, inset_px: float, radius_px: float):
    """``params`` (FoldParams or PickPlaceParams) with every pick at least ``inset_px`` inside the
    cloth: a pick nearer the outline (or off it) moves to the nearest pixel that deep, within
    ``radius_px``, and its place moves by the same vector, so the carried layer lands as planned.
    A corner keypoint sits on the outline and a thin corner tip can leave it just off the mask,
    where the fingers close on nothing; retried unchanged the step fails the same way each time.
    A pick with no such pixel nearby is left where it is (the skill reports the miss)."""
    m = np.asarray(mask, dtype=np.uint8)
    depth = cv2.distanceTransform(np.pad(m, 1), cv2.DIST_L2, 5)[1:-1, 1:-1]
    vs, us = np.nonzero(depth >= max(float(inset_px), 1.0))
    inside = np.column_stack([us, vs]).astype(float)

    def move(pick, place):
        new = _onto_cloth(inside, pick, radius_px)
        if new is None or new == pick:
            return pick, place
        shift = np.subtract(new, pick)
        return new, (float(place[0] + shift[0]), float(place[1] + shift[1]))

    if isinstance(params, FoldParams):
        pairs = [move(tuple(a), tuple(b)) for a, b in zip(params.picks_px, params.places_px)]
        return replace(params, picks_px=tuple(a for a, _ in pairs), places_px=tuple(b for _, b in pairs))
    if isinstance(params, PickPlaceParams):
        pick, place = move(tuple(params.pick_px), tuple(params.place_px))
        out = replace(params, pick_px=pick, place_px=place)
        if params.pick2_px is not None and params.place2_px is not None:
            pick2, place2 = move(tuple(params.pick2_px), tuple(params.place2_px))
            out = replace(out, pick2_px=pick2, place2_px=place2)
        return out
    raise TypeError(f"picks_onto_cloth takes FoldParams or PickPlaceParams, got {type(params).__name__}")


@dataclass(frozen=True)
class FoldStep:
    """One step of a fold sequence: a label, the skill that runs it and its planner, called with
    the step's keypoints and the current fabric mask."""

    label: str
    skill: str  # "pick_place" or "fold"
    plan: Callable[[KeypointSet, np.ndarray], object]


def tshirt_steps(config: TshirtFoldConfig) -> tuple[FoldStep, ...]:
    """The paper's order: left sleeve, right sleeve, then shoulders onto the waist.

    Sleeves go over as one-arm folds unless ``config.sleeve_skill`` is "pick_place". Carried by
    pick & place (a straight line 8 cm up), the first sleeve of the flat T-shirt, seed 0, landed
    6.4 cm (mean node distance) from the judge's ideal, 3.4 cm of it sideways, and pulled the body
    1.1 cm; on the fold's arc 1.8 cm, body 0.1 cm (the whole fold: judge 3.38 cm, area 0.87 ->
    2.73 cm, 0.92)."""
    skill = config.sleeve_skill
    sleeve = tshirt_sleeve_fold if skill == "fold" else tshirt_sleeve
    return (FoldStep("left sleeve", skill, lambda kp, mask: sleeve(kp, "left", config)),
            FoldStep("right sleeve", skill, lambda kp, mask: sleeve(kp, "right", config)),
            FoldStep("shoulders to waist", "fold", lambda kp, mask: tshirt_shoulders_to_waist(kp, config)))


def towel_steps(config: TowelFoldConfig) -> tuple[FoldStep, ...]:
    """The first fold from the corner keypoints; later ones, with ``later_folds_from="outline"``,
    from the folded rectangle's outline (``towel_outline_corners``)."""
    names = ("in half", "in half again", "in half a third time")

    def plan(i: int):
        if i and config.later_folds_from == "outline":
            return lambda kp, mask: towel_half(towel_outline_corners(mask), config)
        return lambda kp, mask: towel_half(kp, config)

    return tuple(FoldStep(names[i] if i < len(names) else f"in half #{i + 1}", "fold", plan(i))
                 for i in range(config.n_folds))
