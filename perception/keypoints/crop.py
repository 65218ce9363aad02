"""Crop-to-cloth: the square around the fabric mask, resized to the net's input size, and back.

Full-resolution 640 x 480 inference does not fit the 30 ms budget on a CPU; a square crop of the
mask's bounding box (plus a margin) resized to 128 px does, and keeps the cloth as large as the
input allows. ``CropTransform`` maps pixels both ways so keypoints come back in full-image pixels.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from kinematics.errors import ConfigError, PerceptionError


@dataclass(frozen=True)
class CropTransform:
    """crop = (full - origin) * scale, with ``origin_px`` the crop's top-left in full-image pixels."""

    origin_px: tuple[float, float]
    scale: float  # crop pixels per full-image pixel
    out_px: int

    def to_crop(self, uv_px) -> np.ndarray:
        return (np.asarray(uv_px, dtype=float) - np.asarray(self.origin_px)) * self.scale

    def to_full(self, uv_crop) -> np.ndarray:
        return np.asarray(uv_crop, dtype=float) / self.scale + np.asarray(self.origin_px)

    @property
    def matrix(self) -> np.ndarray:
        """The 2x3 affine full -> crop that ``cv2.warpAffine`` takes."""
        s = self.scale
        return np.array([[s, 0.0, -s * self.origin_px[0]], [0.0, s, -s * self.origin_px[1]]])

    def warp(self, image: np.ndarray, interpolation: int = cv2.INTER_LINEAR, border_value=0) -> np.ndarray:
        return cv2.warpAffine(image, self.matrix, (self.out_px, self.out_px), flags=interpolation,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=border_value)

    def jittered(self, rng: np.random.Generator, scale_frac: float = 0.06, shift_frac: float = 0.05) -> "CropTransform":
        """A slightly moved and zoomed crop (training augmentation that keeps label semantics)."""
        side = self.out_px / self.scale
        new_side = side * float(np.exp(rng.uniform(-scale_frac, scale_frac)))
        centre = np.asarray(self.origin_px) + side / 2 + rng.uniform(-shift_frac, shift_frac, 2) * side
        o = centre - new_side / 2
        return CropTransform((float(o[0]), float(o[1])), self.out_px / new_side, self.out_px)


def crop_for_mask(mask: np.ndarray, out_px: int = 128, margin_frac: float = 0.08,
                  min_side_px: float = 48.0) -> CropTransform:
    """The square crop around the mask's bounding box with ``margin_frac`` of its side added."""
    if out_px < 8:
        raise ConfigError(f"crop size must be >= 8 px, got {out_px}")
    vs, us = np.nonzero(np.asarray(mask))
    if len(us) == 0:
        raise PerceptionError("cannot crop to an empty fabric mask")
    u0, u1, v0, v1 = us.min(), us.max() + 1, vs.min(), vs.max() + 1
    side = max(u1 - u0, v1 - v0, min_side_px) * (1.0 + 2 * margin_frac)
    cu, cv = (u0 + u1) / 2 - 0.5, (v0 + v1) / 2 - 0.5
    return CropTransform((cu - side / 2, cv - side / 2), out_px / side, out_px)


# Height above the table maps to [0, 1] over this range: a single flat layer of the simulated cloth
# rests ~6 mm up and a folded-over flap ~12 mm above that, far below the ceiling, while a crumpled
# pile's top (which no keypoint decision needs resolved) saturates.
HEIGHT_SCALE_M = 0.05


def height_channel(height_m: np.ndarray) -> np.ndarray:
    """Height above the table (m, NaN where the depth was invalid) -> float32 in [0, 1], NaN -> 0."""
    h = np.asarray(height_m, dtype=np.float32) / np.float32(HEIGHT_SCALE_M)
    return np.clip(np.nan_to_num(h, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)


def crop_input(rgb: np.ndarray, mask: np.ndarray, crop: CropTransform,
               height: np.ndarray | None = None) -> np.ndarray:
    """(4, S, S) float32 net input: RGB in [0, 1] and the fabric mask (so the net need not
    re-learn what the masker already knows); with ``height`` (``height_channel``'s [0, 1] image)
    a fifth channel, the depth image as height above the table: a corner folded onto the cloth
    is a second layer there, while in a uniformly coloured RGB image it is all but invisible."""
    m = np.asarray(mask, dtype=np.uint8)
    rgb_c = crop.warp(np.asarray(rgb), cv2.INTER_LINEAR)
    m_c = crop.warp(m * 255, cv2.INTER_LINEAR)
    x = np.empty((4 if height is None else 5, crop.out_px, crop.out_px), np.float32)
    x[:3] = rgb_c.transpose(2, 0, 1) / 255.0
    x[3] = m_c / 255.0
    if height is not None:
        x[4] = crop.warp(np.asarray(height, dtype=np.float32), cv2.INTER_LINEAR)
    return x
