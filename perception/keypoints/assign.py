"""One image place per keypoint: the heatmap decoding that keeps keypoints apart, and the towel's
canonical corner order on what was detected.

Most of the UNet's large errors are a heatmap peaking on *another* keypoint's label (the left
sleeve's on the right sleeve; waist, shoulder and towel-corner swaps). Two keypoints are never the same
cloth point, so a keypoint whose peak lands on a stronger keypoint's peak is re-read from the rest
of its heatmap (its peak mass then says how sure that second reading is, and the usual detection
threshold applies). Towel corners are renamed by ``order_towel_corners`` on the detected
positions: the paper's labels are a function of where the corners are, so the net only has to
find them.
"""
from __future__ import annotations

import numpy as np
import torch

from perception.keypoints.ordering import order_towel_corner_indices


def heatmap_probabilities(logits) -> np.ndarray:
    """(K, S, S) logits -> (K, S, S) per-keypoint softmax over the pixels."""
    t = torch.as_tensor(logits, dtype=torch.float32)
    K, H, W = t.shape
    return torch.softmax(t.reshape(K, -1), dim=1).reshape(K, H, W).numpy()


def decode_peak(prob: np.ndarray, window: int = 2) -> tuple[np.ndarray, float]:
    """One (S, S) probability map -> (sub-pixel (u, v), peak mass): the argmax refined by the
    probability-weighted mean over its (2*window+1)^2 neighbourhood, whose probability is the mass."""
    H, W = prob.shape
    py, px = np.unravel_index(int(np.argmax(prob)), prob.shape)
    y0, y1, x0, x1 = max(py - window, 0), min(py + window + 1, H), max(px - window, 0), min(px + window + 1, W)
    patch = prob[y0:y1, x0:x1]
    s = float(patch.sum())
    ys, xs = np.mgrid[y0:y1, x0:x1]
    if s <= 0:
        return np.array([float(px), float(py)]), 0.0
    return np.array([(patch * xs).sum() / s, (patch * ys).sum() / s]), s


def decode_peaks(prob: np.ndarray, window: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(K, S, S) probability maps -> ((K, 2) uv, (K,) peak mass), ``decode_peak`` per map."""
    decoded = [decode_peak(m, window) for m in prob]
    return np.array([d[0] for d in decoded]).reshape(-1, 2), np.array([d[1] for d in decoded])


def decode_distinct(logits, channels, min_separation_px: float = 3.0, window: int = 2
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(K, S, S) logits -> ((K, 2) heatmap-pixel uv, (K,) peak mass) as ``decode_peaks``, but among ``channels`` no two keypoints closer than ``min_separation_px``: the weaker of a
    clashing pair is re-decoded with the stronger one's neighbourhood blanked out."""
    prob = heatmap_probabilities(logits).copy()
    _, H, W = prob.shape
    uv, mass = decode_peaks(prob, window)
    ch = [int(c) for c in channels]
    ys, xs = np.mgrid[0:H, 0:W]
    for _ in range(len(ch) * len(ch)):  # each re-decode removes one clash; bounded
        clash = None
        for i, a in enumerate(ch):
            for b in ch[i + 1:]:
                if np.linalg.norm(uv[a] - uv[b]) < min_separation_px:
                    clash = (a, b) if mass[a] >= mass[b] else (b, a)
                    break
            if clash:
                break
        if clash is None:
            break
        keep, redo = clash
        blank = (xs - uv[keep][0]) ** 2 + (ys - uv[keep][1]) ** 2 <= (min_separation_px + window) ** 2
        prob[redo][blank] = 0.0
        uv[redo], mass[redo] = decode_peak(prob[redo], window)
    return uv, mass


def canonical_towel_order(uv_px: np.ndarray, detected: np.ndarray, corner_channels) -> np.ndarray:
    """Index permutation (K,) that renames the towel corner channels by the paper's rule on their
    detected positions; the identity unless all four corners were detected."""
    perm = np.arange(len(uv_px))
    ch = np.asarray(list(corner_channels), dtype=int)
    if len(ch) != 4 or not bool(np.all(detected[ch])):
        return perm
    order = order_towel_corner_indices(uv_px[ch])
    perm[ch] = ch[order]
    return perm
