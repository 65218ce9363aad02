"""The keypoint dataset on disk: COCO-keypoints JSON + PNG images, and labels from 3-D points.

Layout of a dataset directory::

    images/000123.png      RGB, 8-bit
    depth/000123.png       camera-z depth, uint16 in units of ``DEPTH_UNIT_M`` (0 = no reading)
    train.json, val.json   COCO keypoints; each image entry also carries its ``camera`` (intrinsics
                           and world_from_camera) so the fabric mask can be recomputed from RGB-D

COCO visibility flags: 0 = not labelled (outside the image), 1 = labelled but occluded, 2 = visible.
One category per fabric with the keypoint names of ``perception.keypoints.base.KEYPOINT_NAMES``,
so real images labelled with any COCO tool can be appended.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from kinematics.camera import PinholeCamera, RGBDFrame
from kinematics.errors import ConfigError, PerceptionError
from perception.keypoints.base import KEYPOINT_NAMES
from perception.keypoints.ordering import order_towel_corner_indices

DEPTH_UNIT_M = 5e-5  # 0.05 mm steps: a flat cloth stands only ~2 mm above the table
CATEGORY_IDS = {"towel": 1, "tshirt": 2}


@dataclass(frozen=True)
class KeypointLabel:
    name: str
    uv_px: tuple[float, float]
    visibility: int  # COCO: 0 outside the image, 1 occluded, 2 visible


@dataclass(frozen=True)
class KeypointSample:
    image_id: int
    fabric: str
    rgb_file: str
    depth_file: str
    camera: PinholeCamera
    labels: tuple[KeypointLabel, ...]
    group: str = ""  # samples sharing a group (one cloth state's rotations) stay in one split

    def load_frame(self, root: Path) -> RGBDFrame:
        root = Path(root)
        bgr = cv2.imread(str(root / self.rgb_file), cv2.IMREAD_COLOR)
        d = cv2.imread(str(root / self.depth_file), cv2.IMREAD_UNCHANGED)
        if bgr is None or d is None:
            raise PerceptionError(f"cannot read {self.rgb_file} / {self.depth_file} under {root}")
        depth = d.astype(np.float32) * DEPTH_UNIT_M
        depth[d == 0] = np.nan
        return RGBDFrame(rgb=bgr[..., ::-1].copy(), depth_m=depth, camera=self.camera)


def labels_from_points(camera: PinholeCamera, depth_m: np.ndarray, points_m: dict[str, np.ndarray],
                       fabric: str, occlusion_tol_m: float = 0.003) -> tuple[KeypointLabel, ...]:
    """Project named 3-D keypoints; a keypoint is occluded when the rendered surface in its 3x3
    pixel neighbourhood is everywhere nearer the camera than the point by more than the tolerance.
    Towel corners are renamed corner1..4 by image position (``order_towel_corners``)."""
    names = KEYPOINT_NAMES[fabric]
    missing = [n for n in names if n not in points_m] if fabric == "tshirt" else []
    if missing or (fabric == "towel" and len(points_m) != 4):
        raise ConfigError(f"{fabric} needs points for {names}, got {sorted(points_m)}")
    keys = list(points_m) if fabric == "towel" else list(names)
    xyz = np.array([points_m[k] for k in keys], dtype=float)
    uv = camera.project(xyz)
    z = camera.depth_of(xyz)
    if fabric == "towel":
        order = order_towel_corner_indices(uv)
        uv, z = uv[order], z[order]
    H, W = depth_m.shape
    out = []
    for name, (u, v), zi in zip(names, uv, z):
        if not (0 <= u <= W - 1 and 0 <= v <= H - 1) or zi <= 0:
            out.append(KeypointLabel(name, (float(u), float(v)), 0))
            continue
        ui, vi = int(round(u)), int(round(v))
        patch = depth_m[max(vi - 1, 0):vi + 2, max(ui - 1, 0):ui + 2]
        seen = np.nanmax(patch) >= zi - occlusion_tol_m if np.isfinite(patch).any() else False
        out.append(KeypointLabel(name, (float(u), float(v)), 2 if seen else 1))
    return tuple(out)


def save_frame(root: Path, image_id: int, frame: RGBDFrame) -> tuple[str, str]:
    root = Path(root)
    (root / "images").mkdir(parents=True, exist_ok=True)
    (root / "depth").mkdir(parents=True, exist_ok=True)
    rgb_file, depth_file = f"images/{image_id:06d}.png", f"depth/{image_id:06d}.png"
    cv2.imwrite(str(root / rgb_file), np.ascontiguousarray(frame.rgb[..., ::-1]))
    d = np.nan_to_num(frame.depth_m / DEPTH_UNIT_M, nan=0.0, posinf=0.0)
    cv2.imwrite(str(root / depth_file), np.clip(np.round(d), 0, 65535).astype(np.uint16))
    return rgb_file, depth_file


def _camera_json(c: PinholeCamera) -> dict:
    return {"width": c.width_px, "height": c.height_px, "fx": c.fx_px, "fy": c.fy_px, "cx": c.cx_px,
            "cy": c.cy_px, "world_from_camera": np.asarray(c.world_from_camera).tolist()}


def _camera_from_json(d: dict) -> PinholeCamera:
    return PinholeCamera(int(d["width"]), int(d["height"]), float(d["fx"]), float(d["fy"]), float(d["cx"]),
                         float(d["cy"]), np.asarray(d["world_from_camera"], dtype=float))


def write_coco(path: Path, samples: list[KeypointSample], info: dict | None = None) -> Path:
    cats = [{"id": CATEGORY_IDS[f], "name": f, "supercategory": "fabric", "keypoints": list(KEYPOINT_NAMES[f]),
             "skeleton": []} for f in ("towel", "tshirt")]
    images, anns = [], []
    for i, s in enumerate(samples):
        images.append({"id": s.image_id, "file_name": s.rgb_file, "depth_file": s.depth_file,
                       "width": s.camera.width_px, "height": s.camera.height_px,
                       "camera": _camera_json(s.camera), "group": s.group})
        kp = []
        for lab in s.labels:
            kp += [round(lab.uv_px[0], 3), round(lab.uv_px[1], 3), int(lab.visibility)]
        labelled = [lab.uv_px for lab in s.labels if lab.visibility > 0]
        if labelled:
            a = np.array(labelled)
            bbox = [float(a[:, 0].min()), float(a[:, 1].min()), float(np.ptp(a[:, 0])), float(np.ptp(a[:, 1]))]
        else:
            bbox = [0.0, 0.0, 0.0, 0.0]
        anns.append({"id": i + 1, "image_id": s.image_id, "category_id": CATEGORY_IDS[s.fabric], "keypoints": kp,
                     "num_keypoints": sum(lab.visibility > 0 for lab in s.labels), "bbox": bbox, "iscrowd": 0})
    path = Path(path)
    path.write_text(json.dumps({"info": info or {}, "categories": cats, "images": images, "annotations": anns}))
    return path


def read_coco(path: Path) -> list[KeypointSample]:
    path = Path(path)
    if not path.is_file():
        raise PerceptionError(f"no keypoint annotation file at {path} (run python -m learning.make_keypoint_dataset)")
    d = json.loads(path.read_text())
    fabric_of = {c["id"]: c["name"] for c in d["categories"]}
    names_of = {c["id"]: c["keypoints"] for c in d["categories"]}
    images = {im["id"]: im for im in d["images"]}
    out = []
    for a in d["annotations"]:
        im = images[a["image_id"]]
        fabric = fabric_of[a["category_id"]]
        if fabric not in KEYPOINT_NAMES or tuple(names_of[a["category_id"]]) != KEYPOINT_NAMES[fabric]:
            raise PerceptionError(f"{path}: category {fabric!r} keypoints {names_of[a['category_id']]} "
                                  f"differ from {KEYPOINT_NAMES.get(fabric)}")
        k = np.asarray(a["keypoints"], dtype=float).reshape(-1, 3)
        labels = tuple(KeypointLabel(n, (float(u), float(v)), int(vis))
                       for n, (u, v, vis) in zip(KEYPOINT_NAMES[fabric], k))
        out.append(KeypointSample(int(im["id"]), fabric, im["file_name"], im["depth_file"],
                                  _camera_from_json(im["camera"]), labels, im.get("group", "")))
    return out


def split_by_group(samples: list[KeypointSample], val_fraction: float = 0.2,
                   rng: np.random.Generator | None = None) -> tuple[list[KeypointSample], list[KeypointSample]]:
    """Train/validation split that keeps every group (the rotations of one cloth state) together,
    so the validation images show cloth states the net never saw; stratified by fabric."""
    if not 0 < val_fraction < 1:
        raise ConfigError(f"val_fraction must be in (0, 1), got {val_fraction}")
    rng = rng or np.random.default_rng(0)
    val_groups = set()
    # per fabric, so both garments (whose groups hold 10 vs 36 rotations) get the same fraction
    for fabric in sorted({s.fabric for s in samples}):
        groups = sorted({s.group for s in samples if s.fabric == fabric})
        rng.shuffle(groups)
        n_val = max(1, int(round(val_fraction * len(groups)))) if len(groups) > 1 else 0
        val_groups.update(groups[:n_val])
    return [s for s in samples if s.group not in val_groups], [s for s in samples if s.group in val_groups]
