"""Spatial action maps: the observation rotated through R angles and scaled through S factors.

One view per (rotation, scale) is cut from the full 640 x 480 image with one ``cv2.warpAffine``
each. The affine maps an image pixel ``p`` to the view pixel ``A (p - c) + o`` with
``A = k * s * R(-theta)``: ``c`` is the centre of the cloth's bounding square, ``k`` the zoom that
fits that square x ``margin`` into ``view_px`` at scale 1, ``s`` the view's scale and ``o`` the view
centre. Rotating by ``-theta`` puts every line at image angle ``theta`` onto the view's row axis,
so in every view an action is "the chosen pixel plus fixed offsets along the row":

- fling / pick_drag: grasps at ``(x -/+ grasp_offset_px, y)``; width omega = 2 * offset / (k s);
- pick_place: pick at ``(x, y)``, place at ``(x + place_offset_px, y)``; distance = offset / (k s).

So a larger scale (zoomed in) means a narrower grasp or a shorter pull, as in FlingBot. The view's
own pixel validity (both grasp pixels on the cloth and reachable, pick on cloth and place reachable,
inside the image) is computed by shifting the warped mask / reachability images, masked out before
the argmax, and checked once more in the full image after the chosen pixel is mapped back.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from kinematics.errors import ConfigError, PerceptionError
from perception.grasping.base import PRIMITIVES, GraspAction

LINE_PRIMITIVES = ("fling", "pick_drag")


@dataclass(frozen=True)
class ActionMapConfig:
    """Defaults after FlingBot (64 px views, 12 rotations over 180 deg for the symmetric fling, 8
    scales) and Cloth Funnels (16 rotations over 360 deg where the direction matters)."""

    view_px: int = 64
    margin: float = 1.5  # the view at scale 1 spans the cloth's bounding square x margin (FlingBot)
    min_side_px: float = 80.0  # a tiny crumpled ball still gets a view this wide (image px)
    # FlingBot's 8 scales, shifted toward zooming out: at scale 0.4 a fling spans the whole cloth
    scales: tuple[float, ...] = (0.4, 0.5, 0.6, 0.75, 0.9, 1.1, 1.4, 1.8)
    fling_rotations: int = 12  # over [0, pi): a fling line and its reverse are the same action
    directed_rotations: int = 16  # over [0, 2 pi): pick_place pulls / pick_drag drags one way
    grasp_offset_px: int = 10  # view px from the chosen pixel to each line grasp
    place_offset_px: int = 8  # view px from pick to place
    # line grasps narrower than this (image px; 512 px/m at the workspace) put the grippers into
    # each other: such scales are invalid for that observation (fling, pick_drag)
    min_fling_width_px: float = 60.0
    min_drag_width_px: float = 60.0
    # grasp this far inside the mask edge (image px), so the fingers close on cloth, not beside it
    edge_inset_px: int = 4

    def __post_init__(self):
        if self.view_px < 16 or self.view_px % 16:
            raise ConfigError(f"view_px must be a multiple of 16 (>= 16) for the UNet, got {self.view_px}")
        if not self.scales or any(s <= 0 for s in self.scales):
            raise ConfigError(f"scales must be a non-empty tuple of positive factors, got {self.scales}")
        if self.fling_rotations < 1 or self.directed_rotations < 1:
            raise ConfigError("rotation counts must be >= 1")
        if not 0 < self.grasp_offset_px < self.view_px // 2 or not 0 < self.place_offset_px < self.view_px:
            raise ConfigError(f"offsets must fit inside a {self.view_px} px view: grasp_offset_px="
                              f"{self.grasp_offset_px}, place_offset_px={self.place_offset_px}")
        if self.margin <= 0 or self.min_side_px <= 0 or self.edge_inset_px < 0:
            raise ConfigError("margin and min_side_px must be positive, edge_inset_px >= 0")

    def rotations_rad(self, primitive: str) -> np.ndarray:
        if primitive not in PRIMITIVES:
            raise PerceptionError(f"unknown primitive {primitive!r}; known: {PRIMITIVES}")
        if primitive == "fling":
            return np.arange(self.fling_rotations) * np.pi / self.fling_rotations
        return np.arange(self.directed_rotations) * 2 * np.pi / self.directed_rotations


@dataclass(frozen=True)
class ViewIndex:
    """One pixel of one view: the executed action's address in the value maps."""

    rotation: int
    scale: int
    x_px: int  # view column
    y_px: int  # view row


@dataclass(frozen=True)
class ViewSet:
    """The transformed observation of one primitive: ``images`` (N, C, V, V) float32 with N = R x S
    (rotation-major), per-view validity (N, V, V) bool, and what maps them back."""

    primitive: str
    images: np.ndarray
    valid: np.ndarray
    affines: np.ndarray  # (N, 2, 3) image px -> view px
    rotations_rad: np.ndarray  # (R,)
    scales: np.ndarray  # (S,)
    zoom: float  # k: view px per image px at scale 1
    image_shape: tuple[int, int]

    def flat_index(self, idx: ViewIndex) -> int:
        return idx.rotation * len(self.scales) + idx.scale

    def index_of(self, n: int, x_px: int, y_px: int) -> ViewIndex:
        return ViewIndex(int(n // len(self.scales)), int(n % len(self.scales)), int(x_px), int(y_px))


def _affine(center_px: np.ndarray, zoom: float, scale: float, theta_rad: float, view_px: int) -> np.ndarray:
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    a = zoom * scale * np.array([[c, s], [-s, c]])  # k s R(-theta)
    o = np.array([view_px / 2.0, view_px / 2.0])
    return np.hstack([a, (o - a @ center_px)[:, None]])


def view_frame(mask: np.ndarray, config: ActionMapConfig) -> tuple[np.ndarray, float]:
    """(centre (2,), zoom k) of the views for this mask: its bounding square x margin. Specks far
    from the cloth (a gripper's fingertip the masker let through) would blow the square up to the
    whole image, so only components of at least a tenth of the largest one's area count."""
    if not mask.any():
        raise PerceptionError("fabric mask is empty: no views to score")
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = 1 + np.flatnonzero(areas >= 0.1 * areas.max())
    vs, us = np.nonzero(np.isin(labels, keep))
    center = np.array([(us.min() + us.max()) / 2.0, (vs.min() + vs.max()) / 2.0])
    side = max(float(us.max() - us.min() + 1), float(vs.max() - vs.min() + 1)) * config.margin
    return center, config.view_px / max(side, config.min_side_px)


def observation_channels(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(H, W, 4) float32: RGB in [0, 1] and the fabric mask, the keypoint UNet's input layout."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise PerceptionError(f"rgb must be uint8 (H, W, 3), got {rgb.dtype} {rgb.shape}")
    if mask.shape != rgb.shape[:2]:
        raise PerceptionError(f"mask {mask.shape} does not match the image {rgb.shape[:2]}")
    return np.concatenate([rgb.astype(np.float32) / 255.0, mask[..., None].astype(np.float32)], axis=2)


def _shift_cols(a: np.ndarray, dx: int) -> np.ndarray:
    """out[..., x] = a[..., x + dx], False where x + dx leaves the view."""
    out = np.zeros_like(a)
    if dx > 0:
        out[..., :-dx] = a[..., dx:]
    elif dx < 0:
        out[..., -dx:] = a[..., :dx]
    else:
        out[:] = a
    return out


def view_validity(primitive: str, cloth: np.ndarray, reach: np.ndarray, config: ActionMapConfig) -> np.ndarray:
    """(N, V, V) validity from warped cloth / reachability views (both False outside the image)."""
    if primitive in LINE_PRIMITIVES:
        o = config.grasp_offset_px
        left, right = _shift_cols(cloth & reach, -o), _shift_cols(cloth & reach, o)
        return left & right
    o = config.place_offset_px
    return cloth & reach & _shift_cols(reach, o)


def make_views(rgb: np.ndarray, mask: np.ndarray, primitive: str, config: ActionMapConfig,
               reachable: np.ndarray | None = None) -> ViewSet:
    """All R x S views of one observation for ``primitive``; ``reachable`` is an optional bool
    (H, W) image of pixels the arms can act on (None: every pixel in the image)."""
    mask = np.asarray(mask, dtype=bool)
    obs = observation_channels(rgb, mask)
    h, w = mask.shape
    reach = np.ones((h, w), dtype=np.uint8) if reachable is None else np.asarray(reachable, dtype=np.uint8)
    if reach.shape != (h, w):
        raise PerceptionError(f"reachability image {reach.shape} does not match the mask {(h, w)}")
    center, zoom = view_frame(mask, config)
    rots = config.rotations_rad(primitive)
    scales = np.asarray(config.scales, dtype=float)
    v = config.view_px
    n = len(rots) * len(scales)
    images = np.empty((n, obs.shape[2], v, v), dtype=np.float32)
    cloth = np.empty((n, v, v), dtype=bool)
    reach_v = np.empty((n, v, v), dtype=bool)
    affines = np.empty((n, 2, 3))
    mask8 = graspable(mask, config).astype(np.uint8)
    i = 0
    for theta in rots:
        for s in scales:
            m = _affine(center, zoom, float(s), float(theta), v)
            affines[i] = m
            images[i] = cv2.warpAffine(obs, m, (v, v), flags=cv2.INTER_LINEAR,
                                       borderMode=cv2.BORDER_CONSTANT, borderValue=0).transpose(2, 0, 1)
            cloth[i] = cv2.warpAffine(mask8, m, (v, v), flags=cv2.INTER_NEAREST, borderValue=0) > 0
            reach_v[i] = cv2.warpAffine(reach, m, (v, v), flags=cv2.INTER_NEAREST, borderValue=0) > 0
            i += 1
    valid = view_validity(primitive, cloth, reach_v, config)
    if primitive in LINE_PRIMITIVES:
        min_w = config.min_fling_width_px if primitive == "fling" else config.min_drag_width_px
        widths = 2.0 * config.grasp_offset_px / (zoom * scales)
        valid.reshape(len(rots), len(scales), v, v)[:, widths < min_w] = False
    return ViewSet(primitive, images, valid, affines, rots, scales, zoom, (h, w))


def graspable(mask: np.ndarray, config: ActionMapConfig) -> np.ndarray:
    """The fabric mask shrunk by ``edge_inset_px``: where a grasp may land."""
    if config.edge_inset_px == 0:
        return mask
    r = config.edge_inset_px
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.erode(mask.astype(np.uint8), kernel) > 0


def view_to_image(views: ViewSet, n: int, xy_view: np.ndarray) -> np.ndarray:
    """View ``n`` pixels (M, 2) (x, y) -> full-image pixels (M, 2) (u, v)."""
    m = views.affines[n]
    a, t = m[:, :2], m[:, 2]
    return (np.atleast_2d(np.asarray(xy_view, dtype=float)) - t) @ np.linalg.inv(a).T


def decode(views: ViewSet, idx: ViewIndex, config: ActionMapConfig, value: float = 0.0) -> GraspAction:
    """The (C, theta, omega, phi) of the view pixel ``idx`` in full-image terms (phi = 0: the wrist
    rotation is not part of the learned action space)."""
    n = views.flat_index(idx)
    theta = float(views.rotations_rad[idx.rotation])
    px_per_view = 1.0 / (views.zoom * float(views.scales[idx.scale]))
    c = view_to_image(views, n, [[idx.x_px, idx.y_px]])[0]
    if views.primitive in LINE_PRIMITIVES:
        width = 2.0 * config.grasp_offset_px * px_per_view
    else:
        width = config.place_offset_px * px_per_view
    return GraspAction(views.primitive, (float(c[0]), float(c[1])), theta, float(width), 0.0, value=float(value))


def action_pixels(action: GraspAction) -> tuple[np.ndarray, np.ndarray]:
    """The two image pixels an action acts on: (grasp 1, grasp 2) for line grasps, (pick, place)."""
    c = np.asarray(action.center_px, dtype=float)
    d = np.array([np.cos(action.angle_rad), np.sin(action.angle_rad)])
    if action.width_px is None:
        raise PerceptionError("action maps produce explicit widths; width_px=None is not decodable here")
    if action.primitive in LINE_PRIMITIVES:
        return c - action.width_px / 2 * d, c + action.width_px / 2 * d
    return c, c + action.width_px * d


def valid_in_image(action: GraspAction, mask: np.ndarray, reachable: np.ndarray | None) -> bool:
    """The full-resolution check of what the view masks approximated; ``mask`` is where grasps
    may land (``graspable``)."""
    h, w = mask.shape
    p1, p2 = action_pixels(action)
    pts = np.round(np.stack([p1, p2])).astype(int)
    if not ((pts[:, 0] >= 0) & (pts[:, 0] < w) & (pts[:, 1] >= 0) & (pts[:, 1] < h)).all():
        return False
    reach_ok = True if reachable is None else bool(reachable[pts[:, 1], pts[:, 0]].all())
    if action.primitive in LINE_PRIMITIVES:
        return bool(mask[pts[:, 1], pts[:, 0]].all()) and reach_ok
    return bool(mask[pts[0, 1], pts[0, 0]]) and reach_ok


def best_actions(views: ViewSet, values: np.ndarray, config: ActionMapConfig, mask: np.ndarray,
                 reachable: np.ndarray | None, k: int, min_separation_px: float = 6.0
                 ) -> list[tuple[GraspAction, ViewIndex]]:
    """Up to ``k`` valid actions by value, best first: invalid view pixels are set to -inf before
    the ordering, each survivor is re-checked in the full image, near-duplicates (same rotation and
    scale, centres closer than ``min_separation_px`` image px) are skipped."""
    values = np.asarray(values, dtype=np.float64)
    if values.shape != views.valid.shape:
        raise PerceptionError(f"value maps {values.shape} do not match the views {views.valid.shape}")
    scored = np.where(views.valid, values, -np.inf).reshape(-1)
    mask = graspable(mask, config)
    n_valid = int(views.valid.sum())
    v = config.view_px
    out: list[tuple[GraspAction, ViewIndex]] = []
    for flat in _best_first(scored, n_valid, head=max(64 * k, 256)):
        n, rem = divmod(int(flat), v * v)
        y, x = divmod(rem, v)
        idx = views.index_of(n, x, y)
        act = decode(views, idx, config, scored[flat])
        if not valid_in_image(act, mask, reachable):
            continue
        if any(i.rotation == idx.rotation and i.scale == idx.scale
               and np.hypot(a.center_px[0] - act.center_px[0], a.center_px[1] - act.center_px[1]) < min_separation_px
               for a, i in out):
            continue
        out.append((act, idx))
        if len(out) >= k:
            break
    return out


def _best_first(scored: np.ndarray, n_valid: int, head: int):
    """Indices of the ``n_valid`` finite scores, highest first; sorts only the top ``head`` unless
    the caller keeps asking (a full sort of ~400k view pixels costs tens of ms)."""
    if n_valid <= head:
        yield from np.argsort(-scored, kind="stable")[:n_valid]
        return
    top = np.argpartition(-scored, head)[:head]
    top = top[np.argsort(-scored[top], kind="stable")]
    yield from top
    seen = set(top.tolist())
    for i in np.argsort(-scored, kind="stable")[:n_valid]:
        if int(i) not in seen:
            yield i
