"""The left-right mirror of a keypoint crop: renamed labels for training, the mirrored average at test time.

The mirror image of a simulated T-shirt is a real state of the same shirt: it is one sheet with a
symmetric outline, so its mirror is the shirt turned over with left and right exchanged. Towel
corners are named by the paper's position rule, which the mirror turns counter-clockwise, so
training renames them by the rule again. At test time only the T-shirt is averaged with its mirror
(``MIRROR_AVERAGED``): a towel's corner channels have no fixed partner in the mirrored pass, and
pairing them by where their heatmaps peak made the held-out towel error worse, while the
T-shirt's fell by a third.
"""
from __future__ import annotations

import numpy as np
import torch

from perception.keypoints.channels import ALL_KEYPOINTS, channels_of
from perception.keypoints.ordering import order_towel_corner_indices


def mirror_permutation() -> np.ndarray:
    """(K,) channel index of each channel's mirror partner: the T-shirt's left_X <-> right_X."""
    index = {k: i for i, k in enumerate(ALL_KEYPOINTS)}
    perm = np.arange(len(ALL_KEYPOINTS))
    for (fabric, name), i in index.items():
        for a, b in (("left_", "right_"), ("right_", "left_")):
            if fabric == "tshirt" and name.startswith(a):
                perm[i] = index[(fabric, b + name[len(a):])]
    return perm


MIRROR = mirror_permutation()
MIRROR_AVERAGED = ("tshirt",)
_TOWEL = np.array(channels_of("towel"))


def mirror_labels(uv_crop: np.ndarray, visible: np.ndarray, fabric: str, side_px: int):
    """Labels of the left-right mirrored crop: u -> side - 1 - u, the T-shirt's left/right
    keypoints exchanged, towel corners renamed by the paper's rule. None when the towel's order
    cannot be recomputed (a corner without a position)."""
    uv = np.array(uv_crop, dtype=float)
    uv[:, 0] = side_px - 1 - uv[:, 0]
    uv, vis = uv[MIRROR], np.asarray(visible)[MIRROR]
    if fabric == "towel":
        if not np.all(np.isfinite(uv[_TOWEL])):
            return None
        order = _TOWEL[order_towel_corner_indices(uv[_TOWEL])]
        uv[_TOWEL], vis[_TOWEL] = uv[order], vis[order]
    return uv, vis


def mirrored_average(heat: torch.Tensor, vis: torch.Tensor, heat_m: torch.Tensor, vis_m: torch.Tensor,
                     fabrics) -> tuple[torch.Tensor, torch.Tensor]:
    """Average of the net's logits on a batch of crops (``heat`` (B, K, S, S), ``vis`` (B, K)) and
    on their mirror images (``heat_m``, ``vis_m``), mapped back: flipped, left/right exchanged.
    ``fabrics``: each crop's fabric; only those in ``MIRROR_AVERAGED`` are averaged, only on their channels."""
    heat_m = torch.flip(heat_m.float(), dims=[3])[:, torch.as_tensor(MIRROR)]
    vis_m = vis_m.float()[:, torch.as_tensor(MIRROR)]
    out_h, out_v = heat.float().clone(), vis.float().clone()
    for b, fabric in enumerate(fabrics):
        if fabric not in MIRROR_AVERAGED:
            continue
        ch = torch.as_tensor(channels_of(fabric))
        out_h[b, ch] = (out_h[b, ch] + heat_m[b, ch]) / 2
        out_v[b, ch] = (out_v[b, ch] + vis_m[b, ch]) / 2
    return out_h, out_v
