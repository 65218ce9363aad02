"""The mirror: training labels renamed consistently, and the test-time average mapped back."""
import numpy as np
import pytest
import torch

from perception.keypoints.channels import ALL_KEYPOINTS, channels_of
from perception.keypoints.mirror import MIRROR, mirror_labels, mirrored_average
from perception.keypoints.ordering import order_towel_corners


def _channel(fabric, name):
    return ALL_KEYPOINTS.index((fabric, name))


def test_mirror_exchanges_the_tshirts_sides():

    rng = np.random.default_rng(1)
    uv = rng.uniform(0, 127, (len(ALL_KEYPOINTS), 2))
    vis = rng.random(len(ALL_KEYPOINTS)) < 0.5
    m_uv, m_vis = mirror_labels(uv, vis, "tshirt", 128)
    for a, b in (("left_sleeve", "right_sleeve"), ("left_shoulder", "right_shoulder"), ("left_waist", "right_waist")):
        ia, ib = _channel("tshirt", a), _channel("tshirt", b)
        assert m_uv[ia] == pytest.approx([127 - uv[ib][0], uv[ib][1]])
        assert m_vis[ia] == vis[ib] and m_vis[ib] == vis[ia]


def test_mirror_renames_towel_corners_by_the_papers_rule():

    uv = np.full((len(ALL_KEYPOINTS), 2), np.nan)
    corners = np.array([[20.0, 30.0], [100.0, 20.0], [110.0, 90.0], [30.0, 100.0]])  # corner1..4, clockwise
    ch = [_channel("towel", f"corner{i}") for i in range(1, 5)]
    uv[ch] = corners
    vis = np.zeros(len(ALL_KEYPOINTS), bool)
    vis[ch[1]] = True  # only the top-right corner is visible
    m_uv, m_vis = mirror_labels(uv, vis, "towel", 128)
    mirrored = corners.copy()
    mirrored[:, 0] = 127 - mirrored[:, 0]
    assert m_uv[ch] == pytest.approx(order_towel_corners(mirrored))
    # the visible corner (100, 20) mirrors to (27, 20): the new top-left, corner1
    assert m_vis[ch].tolist() == [True, False, False, False]
    uv[ch[2]] = np.nan
    assert mirror_labels(uv, vis, "towel", 128) is None


def _peaked(peaks_uv, size=16):
    """(C, size, size) logits with one sharp peak per channel."""
    h = torch.full((len(peaks_uv), size, size), -5.0)
    for c, (u, v) in enumerate(peaks_uv):
        h[c, v, u] = 5.0
    return h


def test_mirrored_average_maps_a_mirror_consistent_answer_back_to_itself():
    rng = np.random.default_rng(0)
    K, S = len(ALL_KEYPOINTS), 16
    peaks = rng.integers(0, S, (K, 2))
    heat = _peaked(peaks)[None]
    vis = torch.from_numpy(rng.normal(size=(1, K))).float()
    # What a perfectly mirror-trained net answers on the flipped crop: flipped maps, partners' channels.
    heat_m = torch.flip(heat, dims=[3])[:, torch.as_tensor(MIRROR)]
    vis_m = vis[:, torch.as_tensor(MIRROR)]
    h, v = mirrored_average(heat, vis, heat_m, vis_m, ["tshirt"])
    ch = channels_of("tshirt")
    assert torch.allclose(h[0, ch], heat[0, ch]) and torch.allclose(v[0, ch], vis[0, ch])
    # A towel keeps its single pass, whatever the mirrored pass said.
    h, v = mirrored_average(heat, vis, torch.zeros_like(heat_m), torch.zeros_like(vis_m), ["towel"])
    assert torch.equal(h, heat) and torch.equal(v, vis)
    # Only the crop's own fabric's channels are averaged.
    h, _ = mirrored_average(heat, vis, torch.zeros_like(heat_m), vis_m, ["tshirt"])
    towel = channels_of("towel")
    assert torch.equal(h[0, towel], heat[0, towel]) and not torch.equal(h[0, ch], heat[0, ch])
