import numpy as np

from perception.keypoints.assign import canonical_towel_order, decode_distinct
from perception.keypoints.ordering import order_towel_corner_indices
from perception.keypoints.unet import decode_heatmaps


def _logits(peaks, size=32, k=3):
    """(k, S, S) logits with the listed (channel, u, v, height) bumps."""
    ys, xs = np.mgrid[0:size, 0:size]
    out = np.full((k, size, size), -5.0)
    for c, u, v, h in peaks:
        out[c] = np.maximum(out[c], h - ((xs - u) ** 2 + (ys - v) ** 2) / 2.0)
    return out


def test_a_keypoint_peaking_on_a_stronger_one_is_read_from_its_second_peak():
    # channel 1's strongest peak sits on channel 0's (a sleeve swap); its second peak is at (25, 20)
    logits = _logits([(0, 8, 8, 12.0), (1, 8, 8, 9.0), (1, 25, 20, 8.0), (2, 16, 28, 10.0)])
    raw_uv, _ = decode_heatmaps(logits)
    assert np.linalg.norm(raw_uv[0] - raw_uv[1]) < 1.0
    uv, mass = decode_distinct(logits, [0, 1, 2])
    assert np.allclose(uv[0], [8, 8], atol=0.2) and np.allclose(uv[1], [25, 20], atol=0.2)
    assert np.allclose(uv[2], raw_uv[2])
    assert 0 < mass[1] < 1


def test_channels_outside_the_fabric_are_left_alone():
    logits = _logits([(0, 8, 8, 12.0), (1, 8, 8, 9.0), (1, 25, 20, 8.0)])
    uv, _ = decode_distinct(logits, [0, 2])
    assert np.linalg.norm(uv[0] - uv[1]) < 1.0


def test_towel_corners_are_renamed_by_position_only_when_all_four_were_found():
    true = np.array([[100.0, 100.0], [300.0, 110.0], [310.0, 300.0], [90.0, 290.0]])
    swapped = true[[0, 2, 1, 3]]
    uv = np.vstack([swapped, [[5.0, 5.0]] * 2])  # two further (T-shirt) channels stay put
    perm = canonical_towel_order(uv, np.ones(6, bool), [0, 1, 2, 3])
    assert np.allclose(uv[perm][:4], true[order_towel_corner_indices(true)])
    assert list(perm[4:]) == [4, 5]
    det = np.array([True, True, False, True, True, True])
    assert list(canonical_towel_order(uv, det, [0, 1, 2, 3])) == list(range(6))
