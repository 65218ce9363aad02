"""Quasi-static candidates that put a misplaced part back where the flat garment has it.

The outline-only pick & place pulls a mask extreme 40 px outward; on a T-shirt whose body lies flat
and whose sleeves lie folded over the body or up beside the neck, that nudges the outline and never
moves a sleeve. Here the flat calibration capture is registered to what the camera sees now
(``perception.registration``) in two ways, and each misplaced part gets a candidate that carries
it to where it belongs:

- the outline: the flat mask placed where it overlaps the cloth most; an uncovered part of it is a
  flap folded over or under (its tip lies reflected across the fold) or a part lying elsewhere
  (a sleeve pointing the wrong way beside it);
- the keypoints: the flat template fitted to the detected shoulders and waist corners; a detected
  cuff far from its registered place is carried there.

Pick & place lifts the part and puts it down there; pick & drag drags it there along the table
while the other arm pins the body at the registered body point farthest from the part's line (so
the hold is on the body, not on a sleeve lying over it). Eq. 3 and Eq. 4 still choose the
primitive class; these candidates rank before the outline policy's.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from kinematics.camera import RGBDFrame
from kinematics.errors import ConfigError
from perception.grasping.base import GraspAction
from perception.keypoints.base import KeypointSet
from perception.registration import (FlatTemplate, OutlineRegistration, PartOffset, Registration, mask_heights_m,
                                     mask_points_m, misplacements, part_offsets, register, register_outline)

# The parts a restore may move, per fabric, each with the shoulder it hangs from (None: a body part).
MOVABLE_PARTS: dict[str, dict[str, str | None]] = {
    "tshirt": {"left_sleeve": "left_shoulder", "right_sleeve": "right_shoulder",
               "left_waist": None, "right_waist": None},
    "towel": {},
}

# Body points (fractions along the template's hem -> shoulder and left -> right) the drag may pin.
_HOLD_FRACTIONS = ((0.5, 0.25), (0.5, 0.5), (0.25, 0.3), (0.75, 0.3), (0.3, 0.6), (0.7, 0.6))

# Candidate values rank every restore before the outline policy's (at most ~3 + bonus there), the
# outline's before the keypoints' (the detector misses or mislabels keypoints on a half-unfolded
# shirt more often than the mask misses cloth).
_VALUE_OUTLINE = 20.0
_VALUE_KEYPOINTS = 10.0


@dataclass(frozen=True)
class RestoreConfig:
    min_offset_m: float = 0.06  # parts closer than this to their place are left alone
    # Body parts move only when they lie this far off: a waist corner is also an anchor, and the
    # fit spreads its own error over the anchors.
    min_body_offset_m: float = 0.08
    inset_px: float = 4.0  # the pick moves this far onto the cloth, so the fingers close on it
    min_hold_separation_px: float = 60.0  # the two arms' grasps (the validity check wants 0.17 m)
    max_residual_m: float = 0.06  # registration (perception.registration.register)
    # Outline registration: below this IoU of the placed flat mask with the cloth, the cloth is too
    # far from flat for its uncovered parts to mean anything. At 0.5 the restore acted on crumpled
    # T-shirts lying at coverage 0.70-0.75 and lost 0.07-0.52 per action (development seeds 2000,
    # 2001: the pinch took a body still folded and the carry dragged the shirt); a sleeve folded
    # over a flat body registers at 0.86-0.90.
    min_outline_iou: float = 0.8
    min_part_area_m2: float = 0.008  # uncovered outline parts smaller than this are edge noise
    use_keypoints: bool = True
    # A part's place can lie outside both arms' reach (a flat sleeve's cuff comes within 0.23 m of
    # an arm base): each part is also offered carried this fraction of the way, best first, and
    # the caller's validity check keeps the first one the arms reach.
    pull_fractions: tuple[float, ...] = (1.0, 0.85, 0.7, 0.55)
    # A pick & place restore carries the part lift_fraction * its carry distance high (clipped to
    # lift_range_m), so a flap turns back over its fold like a page instead of being dragged
    # flat across the cloth under it; None: the caller's default lift.
    lift_fraction: float | None = 0.5
    # At most 0.08: lifted 0.15 m, a pick that caught the body lifted the whole shirt (0.728 -> 0.210).
    lift_range_m: tuple[float, float] = (0.05, 0.08)
    # After a restore loses more than max_loss coverage, restores sit out the next
    # cooldown_actions actions (trees.grasps.restore_cooling): on a crumpled shirt whose body is
    # not flat, restore drags lost 0.02-0.09 each in a row (development seed 2000).
    max_loss: float = 0.01
    cooldown_actions: int = 3
    # Tell a part bunched along its fold (picked at the fold) from a flap (picked at its reflected
    # tip) by the cloth's height there; None: every uncovered part next to cloth is a flap. Off:
    # a sleeve folded over a flat body stands 1-2 cm high at the shoulder and was read as bunched
    # (sleeve_over, development seed 2000: 0.901 -> 0.868, as a flap 0.901 -> 0.936), and the one
    # truly rolled edge tried did not unroll when dragged (0.638 -> 0.636).
    bunched_height_m: float | None = None
    # The primitives the restore proposes for. Pick & drag only: a restore pick & place, lifting
    # what the pinch caught, took the whole towel or shirt when that was the layer under the part
    # (census, development seeds: towel 0.832 -> 0.583, T-shirt 0.728 -> 0.210); dragged with the
    # body pinned, the same parts gained or lost a little (towel +0.062 .. -0.051).
    primitives: tuple[str, ...] = ("pick_drag",)
    # The garments it acts on. The T-shirt: on a sleeve folded over a flat body it ends above the
    # outline policy on 3 of 4 development seeds (docs/results/tshirt-sleeve-over-restore-ab). Not
    # the towel: in the crumpled-towel census its drags moved coverage by -0.051 .. +0.062, mean
    # -0.015 over nine, and folded towels stayed 2 of 5 (docs/results/census-towel-crumpled).
    fabrics: tuple[str, ...] = ("tshirt",)

    def __post_init__(self):
        for n in ("min_offset_m", "min_body_offset_m", "min_hold_separation_px", "max_residual_m",
                  "min_outline_iou", "min_part_area_m2"):
            v = getattr(self, n)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ConfigError(f"RestoreConfig.{n} must be positive, got {v!r}")
        bad = [p for p in self.primitives if p not in ("pick_place", "pick_drag")]
        if bad:
            raise ConfigError(f"RestoreConfig.primitives: the restore proposes pick_place and pick_drag only, got {bad}")


def _onto_cloth(mask: np.ndarray, p: np.ndarray, inset_px: float, radius_px: float = 25.0) -> np.ndarray | None:
    """``p`` if it and its surroundings within ``inset_px`` are cloth, else the nearest pixel
    within ``radius_px`` that is at least ``inset_px`` inside the cloth; None if there is none."""
    h, w = mask.shape
    r = int(np.ceil(radius_px))
    u0, v0 = int(round(float(p[0]))), int(round(float(p[1])))
    lo_u, hi_u, lo_v, hi_v = max(0, u0 - r), min(w, u0 + r + 1), max(0, v0 - r), min(h, v0 + r + 1)
    if lo_u >= hi_u or lo_v >= hi_v:
        return None
    import cv2

    window = mask[lo_v:hi_v, lo_u:hi_u].astype(np.uint8)
    inside = cv2.distanceTransform(np.pad(window, 1), cv2.DIST_L2, 3)[1:-1, 1:-1] > inset_px
    vs, us = np.nonzero(inside)
    if not len(us):
        return None
    d2 = (us + lo_u - p[0]) ** 2 + (vs + lo_v - p[1]) ** 2
    i = int(np.argmin(d2))
    if d2[i] > radius_px ** 2:
        return None
    return np.array([us[i] + lo_u, vs[i] + lo_v], dtype=float)


def _point_segment_px(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-9), 0.0, 1.0))
    return float(np.linalg.norm(a + t * ab - p))


@dataclass(frozen=True)
class RestoreTarget:
    """One misplaced part: where it lies, where it belongs (pixels), how much it matters, and
    whether it lies over or under other cloth ("flap") or beside it ("moved")."""

    pick_px: np.ndarray
    target_px: np.ndarray
    value: float
    kind: str
    to_px: Callable  # template metres -> pixels now, by the registration that found the part
    part: PartOffset | None = None  # the keypoint, for keypoint-registered parts


class RestorePlanner:
    """Registration-based candidates for pick & place and pick & drag (see the module docstring)."""

    name = "registered_restore"

    def __init__(self, template: FlatTemplate, config: RestoreConfig | None = None):
        self.template = template
        self.config = config or RestoreConfig()
        self._outline_cache = None  # (frame and mask key, registration): one registration per observation

    def misplaced(self, frame: RGBDFrame, keypoints: KeypointSet | None,
                  reg: Registration | None = None) -> list[PartOffset]:
        """The movable detected parts that lie off their registered place, most misplaced first
        (``reg``: the keypoint registration, when the caller has it already)."""
        if keypoints is None or keypoints.fabric != self.template.fabric:
            return []
        reg = reg or register(self.template, keypoints, frame.camera, self.config.max_residual_m)
        if reg is None:
            return []
        parts = MOVABLE_PARTS.get(self.template.fabric, {})
        out = []
        for o in part_offsets(self.template, reg, keypoints, frame.camera):
            if o.name not in parts:
                continue
            bar = self.config.min_offset_m if parts[o.name] is not None else self.config.min_body_offset_m
            if o.name in reg.anchors and o.offset_m < self.config.min_body_offset_m:
                continue
            if o.offset_m >= bar:
                out.append(o)
        return out

    def outline(self, frame: RGBDFrame, mask: np.ndarray) -> OutlineRegistration | None:
        """The flat outline registered to the cloth now, or None (no outline in the template, or
        the overlap is below ``min_outline_iou``)."""
        if self.template.outline_m is None:
            return None
        mask = np.asarray(mask, dtype=bool)
        key = (id(frame), mask.shape, hash(np.packbits(mask).tobytes()))
        if self._outline_cache is None or self._outline_cache[0] != key:
            reg = register_outline(self.template.outline_m, mask_points_m(mask, frame.camera),
                                   allow_mirror=self.template.fabric != "towel",
                                   now_heights_m=mask_heights_m(mask, frame.depth_m, frame.camera))
            self._outline_cache = (key, reg)
        reg = self._outline_cache[1]
        return reg if reg is not None and reg.iou >= self.config.min_outline_iou else None

    def targets(self, frame: RGBDFrame, mask: np.ndarray, keypoints: KeypointSet | None) -> list[RestoreTarget]:
        """Every misplaced part found, best first (none for a garment not in ``config.fabrics``)."""
        if self.template.fabric not in self.config.fabrics:
            return []
        cam = frame.camera
        out = []

        def to_px(p_m):
            return cam.project(np.array([[p_m[0], p_m[1], 0.0]]))[0]

        reg = self.outline(frame, mask)
        if reg is not None:
            def outline_map(p_m, reg=reg):
                return to_px(reg.apply(np.asarray(p_m, float))[0])
            for m in misplacements(reg, self.config.min_part_area_m2, bunched_height_m=self.config.bunched_height_m):
                out.append(RestoreTarget(to_px(m.pick_m), to_px(m.target_m), _VALUE_OUTLINE + m.area_m2, m.kind,
                                         outline_map))
        # Keypoints alone only where there is no outline to say the cloth lies nearly flat: on
        # crumpled shirts at coverage 0.67-0.77 their drags moved coverage by +0.049 .. -0.133.
        near_flat = reg is not None or self.template.outline_m is None
        if (self.config.use_keypoints and near_flat and keypoints is not None
                and keypoints.fabric == self.template.fabric):
            kreg = register(self.template, keypoints, cam, self.config.max_residual_m)
            if kreg is not None:
                def kp_map(p_m, kreg=kreg):
                    return to_px(kreg.apply(np.asarray(p_m, float))[0])
                for o in self.misplaced(frame, keypoints, kreg):
                    out.append(RestoreTarget(o.now_px, o.target_px, _VALUE_KEYPOINTS + o.offset_m, "moved", kp_map, o))
        return sorted(out, key=lambda t: -t.value)

    def candidates(self, frame: RGBDFrame, mask: np.ndarray, primitive: str,
                   keypoints: KeypointSet | None = None) -> list[GraspAction]:
        if primitive not in self.config.primitives:
            return []
        mask = np.asarray(mask, dtype=bool)
        out = []
        for t in self.targets(frame, mask, keypoints):
            pick = _onto_cloth(mask, t.pick_px, self.config.inset_px)
            if pick is None:
                continue
            for k, frac in enumerate(self.config.pull_fractions):
                target_px = pick + frac * (t.target_px - pick)
                out += self._one(primitive, mask, keypoints, pick, target_px, t.value - 0.01 * k, t.to_px, t.part,
                                 frame.camera)
        return sorted(out, key=lambda a: -a.value)

    def _one(self, primitive, mask, keypoints, pick, target_px, value, to_px, part,
             camera=None) -> list[GraspAction]:
        """The candidate that carries ``pick`` to ``target_px`` (none if too short or no hold)."""
        d = target_px - pick
        dist = float(np.linalg.norm(d))
        if dist < 10.0:
            return []
        if primitive == "pick_place":
            lift = None
            if self.config.lift_fraction is not None and camera is not None:
                a, b = camera.pixel_ray_to_plane(np.stack([pick, target_px]), 0.0)[:, :2]
                lo, hi = self.config.lift_range_m
                lift = float(np.clip(self.config.lift_fraction * np.linalg.norm(b - a), lo, hi))
            return [GraspAction("pick_place", (float(pick[0]), float(pick[1])), float(np.arctan2(d[1], d[0])),
                                dist, 0.0, value=value, lift_m=lift, source="restore")]
        shoulder = MOVABLE_PARTS[self.template.fabric].get(part.name) if part is not None else None
        hold = self._hold(mask, to_px, pick, target_px, None if shoulder is None else keypoints.uv(shoulder))
        if hold is None:
            return []
        d = pick - hold
        mid = (hold + pick) / 2
        # first grasp (mid - width/2 along the angle) pins, the second is dragged to the target
        return [GraspAction("pick_drag", (float(mid[0]), float(mid[1])), float(np.arctan2(d[1], d[0])),
                            float(np.linalg.norm(d)), 0.0, value=value,
                            target_px=(float(target_px[0]), float(target_px[1])), source="restore")]

    def _hold(self, mask, to_px, pick: np.ndarray, target_px: np.ndarray,
              anchor: np.ndarray | None) -> np.ndarray | None:
        """The registered body point on the cloth farthest from the part's line (pick to its
        shoulder ``anchor``, or pick to target), at least ``min_hold_separation_px`` from pick and
        target; ``to_px`` maps template metres to pixels now."""
        t = self.template
        names = ("left_waist", "right_waist", "left_shoulder", "right_shoulder")
        if t.fabric != "tshirt" or not all(n in t.keypoints_m for n in names):
            body = [np.mean([t.point(n) for n in t.keypoints_m], axis=0)] if t.keypoints_m else []
        else:
            lw, rw, ls, rs = (t.point(n) for n in names)
            body = []
            for fx, fy in _HOLD_FRACTIONS:
                hem, top = rw + fx * (lw - rw), rs + fx * (ls - rs)
                body.append(hem + fy * (top - hem))
        line_end = target_px if anchor is None else anchor
        best, best_d = None, -1.0
        for p_m in body:
            p = _onto_cloth(mask, to_px(p_m), self.config.inset_px)
            if p is None:
                continue
            sep = min(np.linalg.norm(p - pick), np.linalg.norm(p - target_px))
            if sep < self.config.min_hold_separation_px:
                continue
            d = _point_segment_px(p, pick, line_end)
            if d > best_d:
                best, best_d = p, d
        return best
