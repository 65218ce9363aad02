"""Where each part of the garment belongs: the flat calibration capture registered to what the
camera sees now.

A real cell captures the garment once lying flat (the same capture that gives Eq. 1's flat pixel
count and Eq. 4's d0). Its keypoints, on the table plane, are the template. At run time the body's
keypoints that the detector finds (shoulders and waist corners: the parts a fling lays down flat
first) fix a rigid transform of the template onto the table; every other detected keypoint then
has a place it belongs, and its distance from that place says how misplaced the part is (a sleeve
folded over the body or up beside the neck lies 0.2-0.4 m from its registered cuff position while
the body lies flat).

Rigid, not similarity or affine: the garment does not change size, and a transform free to scale
would shrink the template onto a folded-up shirt and call it in place.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

import numpy as np

from kinematics.camera import PinholeCamera
from kinematics.errors import ConfigError
from perception.keypoints.base import KeypointSet

# Body keypoints that anchor the registration, per fabric. The towel has no anchors: its four
# corners are labelled by their place in the image, not on the cloth, so they cannot name the
# template corner each one belongs to.
ANCHORS: dict[str, tuple[str, ...]] = {
    "tshirt": ("left_shoulder", "right_shoulder", "left_waist", "right_waist"),
    "towel": (),
}


@dataclass(frozen=True)
class FlatTemplate:
    """The garment lying flat: keypoints on the table plane (metres, world x/y)."""

    fabric: str
    keypoints_m: dict  # name -> (x, y)
    source: str = "flat capture"  # or "garment model" when the detector missed a keypoint
    # The flat mask's cloth pixels on the table (N, 2), for register_outline; None: keypoints only
    outline_m: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        for name, p in self.keypoints_m.items():
            if len(p) != 2 or not np.all(np.isfinite(p)):
                raise ConfigError(f"template keypoint {name!r} must be a finite (x, y), got {p!r}")

    def point(self, name: str) -> np.ndarray:
        return np.asarray(self.keypoints_m[name], dtype=float)


@dataclass(frozen=True)
class Registration:
    """``world = R @ template + t`` on the table plane, from the anchors named."""

    rotation: np.ndarray  # (2, 2)
    translation_m: np.ndarray  # (2,)
    anchors: tuple[str, ...]
    rms_residual_m: float

    def apply(self, points_m: np.ndarray) -> np.ndarray:
        return np.atleast_2d(points_m) @ self.rotation.T + self.translation_m

    @property
    def angle_rad(self) -> float:
        return float(np.arctan2(self.rotation[1, 0], self.rotation[0, 0]))


@dataclass(frozen=True)
class PartOffset:
    """One detected keypoint and the place it belongs (pixels and metres on the table)."""

    name: str
    now_px: np.ndarray
    target_px: np.ndarray
    now_m: np.ndarray
    target_m: np.ndarray

    @property
    def offset_m(self) -> float:
        return float(np.linalg.norm(self.target_m - self.now_m))


def fit_rigid_2d(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rotation and translation with ``dst ~ R @ src + t`` (2-D Kabsch, no reflection)."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 2 or len(src) < 2:
        raise ConfigError(f"need two or more matching 2-D points, got {src.shape} and {dst.shape}")
    cs, cd = src.mean(0), dst.mean(0)
    h = (src - cs).T @ (dst - cd)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, d]) @ u.T
    return r, cd - r @ cs


def keypoints_on_table(keypoints: KeypointSet, camera: PinholeCamera, names, table_z_m: float = 0.0) -> dict:
    """Detected keypoints among ``names`` -> their (x, y) on the table plane."""
    out = {}
    for n in names:
        uv = keypoints.uv(n)
        if uv is not None:
            out[n] = camera.pixel_ray_to_plane(uv[None], table_z_m)[0, :2]
    return out


def register(template: FlatTemplate, keypoints: KeypointSet, camera: PinholeCamera,
             max_residual_m: float = 0.06) -> Registration | None:
    """The rigid fit of the template's anchors to the detected ones; None with fewer than two.

    With three or more anchors the largest subset (at least two) whose every anchor fits within
    ``max_residual_m`` wins, ties by RMS: a waist corner turned under or a shoulder hidden by a
    sleeve should not drag the whole template with it."""
    if keypoints.fabric != template.fabric:
        raise ConfigError(f"template is for a {template.fabric}, keypoints for a {keypoints.fabric}")
    seen = keypoints_on_table(keypoints, camera, [a for a in ANCHORS.get(template.fabric, ())
                                                  if a in template.keypoints_m])
    names = sorted(seen)
    if len(names) < 2:
        return None
    best = None
    for k in range(len(names), 1, -1):
        for subset in combinations(names, k):
            src = np.stack([template.point(n) for n in subset])
            dst = np.stack([seen[n] for n in subset])
            r, t = fit_rigid_2d(src, dst)
            res = np.linalg.norm(src @ r.T + t - dst, axis=1)
            if k > 2 and res.max() > max_residual_m:
                continue
            rms = float(np.sqrt(np.mean(res ** 2)))
            if best is None or rms < best.rms_residual_m:
                best = Registration(r, t, subset, rms)
        if best is not None:
            return best
    return best


def part_offsets(template: FlatTemplate, registration: Registration, keypoints: KeypointSet,
                 camera: PinholeCamera, table_z_m: float = 0.0) -> list[PartOffset]:
    """Every detected keypoint of the template with its registered place, most misplaced first."""
    now = keypoints_on_table(keypoints, camera, list(template.keypoints_m), table_z_m)
    out = []
    for name, p in now.items():
        target = registration.apply(template.point(name))[0]
        target_px = camera.project(np.array([[target[0], target[1], table_z_m]]))[0]
        out.append(PartOffset(name, keypoints.uv(name), target_px, p, target))
    return sorted(out, key=lambda o: -o.offset_m)


# ---- the outline: the flat mask registered to the mask now ----

@dataclass(frozen=True)
class OutlineGrid:
    """A metric raster of the table plane: cell (row, col) covers x in [x0 + col * cell, ...),
    y in [y0 + row * cell, ...)."""

    x0_m: float
    y0_m: float
    cell_m: float
    shape: tuple[int, int]

    def cells(self, points_m: np.ndarray) -> np.ndarray:
        """(N, 2) table points -> (N, 2) integer (row, col), unclipped."""
        p = np.atleast_2d(points_m)
        return np.stack([np.floor((p[:, 1] - self.y0_m) / self.cell_m),
                         np.floor((p[:, 0] - self.x0_m) / self.cell_m)], axis=1).astype(int)

    def centres_m(self, rc: np.ndarray) -> np.ndarray:
        rc = np.atleast_2d(rc)
        return np.stack([self.x0_m + (rc[:, 1] + 0.5) * self.cell_m, self.y0_m + (rc[:, 0] + 0.5) * self.cell_m], 1)

    def raster(self, points_m: np.ndarray) -> np.ndarray:
        img = np.zeros(self.shape, bool)
        rc = self.cells(points_m)
        ok = (rc[:, 0] >= 0) & (rc[:, 0] < self.shape[0]) & (rc[:, 1] >= 0) & (rc[:, 1] < self.shape[1])
        img[rc[ok, 0], rc[ok, 1]] = True
        return img


def mask_points_m(mask: np.ndarray, camera: PinholeCamera, stride_px: int = 2, table_z_m: float = 0.0) -> np.ndarray:
    """Cloth pixels of a mask (every ``stride_px``-th row and column) on the table plane."""
    vs, us = np.nonzero(np.asarray(mask, bool)[::stride_px, ::stride_px])
    uv = np.stack([us * stride_px, vs * stride_px], axis=1).astype(float)
    return camera.pixel_ray_to_plane(uv, table_z_m)[:, :2] if len(uv) else np.zeros((0, 2))


def mask_heights_m(mask: np.ndarray, depth_m: np.ndarray, camera: PinholeCamera, stride_px: int = 2,
                   table_z_m: float = 0.0) -> np.ndarray:
    """The cloth's height above the table at the pixels ``mask_points_m`` returns, same order."""
    vs, us = np.nonzero(np.asarray(mask, bool)[::stride_px, ::stride_px])
    uv = np.stack([us * stride_px, vs * stride_px], axis=1).astype(float)
    if not len(uv):
        return np.zeros(0)
    d = np.asarray(depth_m, float)[vs * stride_px, us * stride_px]
    ok = np.isfinite(d) & (d > 0)
    out = np.zeros(len(uv))
    if ok.any():
        out[ok] = camera.deproject(uv[ok], d[ok])[:, 2] - table_z_m
    return out


@dataclass(frozen=True)
class OutlineRegistration:
    """The flat outline placed on the table now: ``world = R @ (p - c) + c + t`` (c its centroid,
    R possibly a mirror for a garment lying face down), and how well it covers the cloth."""

    rotation: np.ndarray
    translation_m: np.ndarray
    centroid_m: np.ndarray
    mirrored: bool
    iou: float
    grid: OutlineGrid
    placed: np.ndarray  # bool raster of the placed flat outline
    seen: np.ndarray  # bool raster of the cloth now
    height: np.ndarray | None = None  # highest cloth height per cell (m above the table), if given

    def apply(self, points_m: np.ndarray) -> np.ndarray:
        return (np.atleast_2d(points_m) - self.centroid_m) @ self.rotation.T + self.centroid_m + self.translation_m


def _filled(img: np.ndarray) -> np.ndarray:
    """A rasterised point set with the holes between its sample points closed."""
    import cv2

    return cv2.morphologyEx(img.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)).astype(bool)


def _rot(a: float, mirrored: bool) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    r = np.array([[c, -s], [s, c]])
    return r @ np.diag([-1.0, 1.0]) if mirrored else r


def _edge(img: np.ndarray) -> np.ndarray:
    import cv2

    return img & ~cv2.erode(img.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)


def register_outline(flat_points_m: np.ndarray, now_points_m: np.ndarray, cell_m: float = 0.01,
                     angle_step_deg: float = 5.0, allow_mirror: bool = True,
                     edge_weight: float = 2.0, now_heights_m: np.ndarray | None = None) -> OutlineRegistration | None:
    """The rigid placement of the flat outline that best explains the cloth now: the most overlap,
    plus ``edge_weight`` per cell of the cloth's edge lying on the outline's edge (within a cell).

    Overlap alone cannot place a folded cloth: a towel folded in half fits anywhere inside its
    flat outline with the same overlap. What a fold leaves unchanged is the rest of the garment's
    edge, so the edge term picks the placement where the unfolded edges coincide. Rotations on an
    ``angle_step_deg`` grid, then 1-degree refinement; the translation for each by FFT
    cross-correlation of the rasters."""
    flat, now = np.asarray(flat_points_m, float), np.asarray(now_points_m, float)
    if len(flat) < 10 or len(now) < 10:
        return None
    c = flat.mean(0)
    radius = float(np.max(np.linalg.norm(flat - c, axis=1))) + 2 * cell_m
    lo = np.minimum(now.min(0), now.mean(0) - radius) - radius
    hi = np.maximum(now.max(0), now.mean(0) + radius) + radius
    n = int(2 ** np.ceil(np.log2(max((hi - lo) / cell_m))))
    grid = OutlineGrid(float(lo[0]), float(lo[1]), cell_m, (n, n))
    import cv2

    seen = cv2.morphologyEx(grid.raster(now).astype(np.uint8), cv2.MORPH_CLOSE,
                            np.ones((3, 3), np.uint8)).astype(bool)
    seen_f = np.fft.rfft2(seen.astype(float))
    seen_edge_f = np.fft.rfft2(_edge(seen).astype(float))
    band_kernel = np.ones((3, 3), np.uint8)
    # the flat outline rotated about its centroid and placed at the grid's centre, then shifted
    centre = grid.centres_m(np.array([[n // 2, n // 2]]))[0]

    def score(a: float, mirrored: bool):
        r = _rot(a, mirrored)
        placed = _filled(grid.raster((flat - c) @ r.T + centre))
        band = cv2.dilate(_edge(placed).astype(np.uint8), band_kernel).astype(float)
        corr = np.fft.irfft2(seen_f * np.conj(np.fft.rfft2(placed.astype(float)))
                             + edge_weight * seen_edge_f * np.conj(np.fft.rfft2(band)), s=(n, n))
        k = int(np.argmax(corr))
        dr, dc = divmod(k, n)
        dr, dc = (dr + n // 2) % n - n // 2, (dc + n // 2) % n - n // 2
        overlap = float(corr.flat[k])
        return overlap, (dr, dc)

    mirrors = (False, True) if allow_mirror else (False,)
    best = None
    for m in mirrors:
        for a in np.deg2rad(np.arange(0.0, 360.0, angle_step_deg)):
            ov, shift = score(float(a), m)
            if best is None or ov > best[0]:
                best = (ov, shift, float(a), m)
    _, _, a0, m0 = best
    for a in a0 + np.deg2rad(np.arange(-angle_step_deg + 1, angle_step_deg, 1.0)):
        ov, shift = score(float(a), m0)
        if ov > best[0]:
            best = (ov, shift, float(a), m0)
    ov, (dr, dc), a, m = best
    r = _rot(a, m)
    t = centre + np.array([dc, dr]) * cell_m - c
    placed = _filled(grid.raster((flat - c) @ r.T + c + t))
    inter = float(np.sum(placed & seen))
    iou = inter / max(float(np.sum(placed | seen)), 1.0)
    height = None
    if now_heights_m is not None:
        height = np.zeros(grid.shape)
        rc = grid.cells(now)
        ok = (rc[:, 0] >= 0) & (rc[:, 0] < n) & (rc[:, 1] >= 0) & (rc[:, 1] < n)
        np.maximum.at(height, (rc[ok, 0], rc[ok, 1]), np.asarray(now_heights_m, float)[ok])
    return OutlineRegistration(r, t, c, m, iou, grid, placed, seen, height)


@dataclass(frozen=True)
class Misplacement:
    """Cloth that lies off the registered outline and where it belongs (table plane, metres)."""

    pick_m: np.ndarray  # where the displaced part lies now (on the cloth)
    target_m: np.ndarray  # where it belongs
    area_m2: float  # the outline area it leaves uncovered
    # "flap" (folded flat over or under: found by reflection), "bunched" (rolled up along the
    # edge it shares with the cloth) or "moved" (lying elsewhere, beside the outline)
    kind: str


def _edge_height(reg: OutlineRegistration, edge: np.ndarray, d_t: float, normal: np.ndarray) -> float:
    """Median of the highest cloth within 3 cm inside the fold edge (the cloth side, away from
    the uncovered part), over the edge's cells."""
    side = -np.sign(d_t) * normal
    hs = []
    for rc in edge:
        p = reg.grid.centres_m(rc[None])[0]
        best = 0.0
        for k in range(1, 4):
            q = reg.grid.cells((p + side * k * reg.grid.cell_m)[None])[0]
            if 0 <= q[0] < reg.grid.shape[0] and 0 <= q[1] < reg.grid.shape[1]:
                best = max(best, float(reg.height[q[0], q[1]]))
        hs.append(best)
    return float(np.median(hs)) if hs else 0.0


def _components(img: np.ndarray, min_cells: int) -> list[np.ndarray]:
    import cv2

    n, labels = cv2.connectedComponents(img.astype(np.uint8), connectivity=8)
    out = []
    for i in range(1, n):
        rc = np.argwhere(labels == i)
        if len(rc) >= min_cells:
            out.append(rc)
    return out


def misplacements(reg: OutlineRegistration, min_area_m2: float = 0.006, open_cells: int = 1,
                  far_edge_fraction: float = 0.8, bunched_height_m: float | None = 0.012) -> list[Misplacement]:
    """The outline's uncovered parts, largest first, each with the cloth that belongs there.

    An uncovered part next to cloth lying outside the outline (a sleeve pointing the wrong way)
    is "moved": the far end of that cloth goes to the far end of the uncovered part. Otherwise it
    is a "flap", folded over or under along the edge it shares with the cloth: its far point
    reflected across that edge is where the flap's tip lies now. Where the cloth along that edge
    stands higher than ``bunched_height_m`` (heights given to ``register_outline``), the part is
    not folded flat but bunched or rolled up along the edge ("bunched"): its tip is at the edge."""
    import cv2

    k = np.ones((2 * open_cells + 1, 2 * open_cells + 1), np.uint8)
    missing = cv2.morphologyEx((reg.placed & ~reg.seen).astype(np.uint8), cv2.MORPH_OPEN, k).astype(bool)
    excess = cv2.morphologyEx((reg.seen & ~reg.placed).astype(np.uint8), cv2.MORPH_OPEN, k).astype(bool)
    cell = reg.grid.cell_m
    min_cells = max(1, int(min_area_m2 / cell ** 2))
    extra = _components(excess, max(1, min_cells // 3))
    seen_near = cv2.dilate(reg.seen.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    out = []
    for comp in _components(missing, min_cells):
        area = len(comp) * cell ** 2
        pts = reg.grid.centres_m(comp)
        moved = None
        for e in extra:
            d = np.min(np.linalg.norm(comp[:, None, :] - e[None, ::4, :], axis=2), axis=0)
            if d.min() <= 3 and (moved is None or len(e) > len(moved)):
                moved = e
        if moved is not None:
            e_pts = reg.grid.centres_m(moved)
            near = np.min(np.linalg.norm(pts[:, None] - e_pts[None, ::4], axis=2), axis=1)
            junction = pts[near <= np.min(near) + 3 * cell].mean(0)
            target = pts[int(np.argmax(np.linalg.norm(pts - junction, axis=1)))]
            pick = e_pts[int(np.argmax(np.linalg.norm(e_pts - junction, axis=1)))]
            out.append(Misplacement(pick, target, area, "moved"))
            continue
        edge = comp[seen_near[comp[:, 0], comp[:, 1]]]
        if len(edge) < 3:
            continue  # an island of outline with no cloth beside it: nothing says where it went
        e_pts = reg.grid.centres_m(edge).astype(np.float32)
        vx, vy, x0, y0 = cv2.fitLine(e_pts, cv2.DIST_L2, 0, 0.01, 0.01).reshape(-1)
        d_line, p_line = np.array([vx, vy], float), np.array([x0, y0], float)
        normal = np.array([-d_line[1], d_line[0]])
        dist = (pts - p_line) @ normal
        # The flap's free edge: the uncovered cells farthest from the fold, by their centre (a
        # corner alone pulls a strand out of a sleeve and leaves the rest rolled).
        far = np.abs(dist) >= far_edge_fraction * np.max(np.abs(dist))
        target = pts[far].mean(0)
        d_t = float((target - p_line) @ normal)
        if (bunched_height_m is not None and reg.height is not None
                and _edge_height(reg, edge, d_t, normal) > bunched_height_m):
            # the cloth nearest the target along the edge, just inside it
            e_all = reg.grid.centres_m(edge)
            foot = e_all[int(np.argmin(np.linalg.norm(e_all - (target - d_t * normal), axis=1)))]
            out.append(Misplacement(foot - np.sign(d_t) * 0.02 * normal, target, area, "bunched"))
            continue
        pick = target - 2 * d_t * normal
        out.append(Misplacement(pick, target, area, "flap"))
    return sorted(out, key=lambda m: -m.area_m2)
