"""benchmarks.keypoint_sizes: the scoring against ground truth and the size list (no pybullet episode)."""
import numpy as np
import pytest

from benchmarks import keypoint_sizes as ks
from perception.keypoints.base import Keypoint, KeypointSet
from perception.keypoints.dataset import KeypointLabel
from sim.garments import TowelSpec

TOWEL = ("corner1", "corner2", "corner3", "corner4")


def _labels(vis=(2, 2, 2, 2)):
    truth = {"corner1": (100.0, 100.0), "corner2": (300.0, 100.0), "corner3": (300.0, 250.0), "corner4": (100.0, 250.0)}
    return tuple(KeypointLabel(n, truth[n], v) for n, v in zip(TOWEL, vis)), truth


def _detected(truth, offsets, missed=()):
    """Each corner moved by its (du, dv) offset; ``missed`` reported not visible."""
    return KeypointSet("towel", tuple(
        Keypoint(n, (truth[n][0] + offsets[n][0], truth[n][1] + offsets[n][1]), 0.9, n not in missed) for n in TOWEL))


def test_scores_errors_detection_and_tolerance_on_a_synthetic_image():
    labels, truth = _labels()
    # 3-4-5 offsets give exact errors: 1, 3, 5 px; corner4 missed
    kps = _detected(truth, {"corner1": (1, 0), "corner2": (0, 3), "corner3": (3, 4), "corner4": (0, 0)},
                    missed=("corner4",))
    im = ks.match(kps, labels, "towel", crop_scale=0.5)
    np.testing.assert_allclose(im.errors_px[:3], [1.0, 3.0, 5.0])
    assert np.isnan(im.errors_px[3])
    s = ks.score([im])
    assert s["detection_rate"] == pytest.approx(0.75)
    assert s["median_px"] == pytest.approx(3.0)
    assert s["p90_px"] == pytest.approx(np.percentile([1.0, 3.0, 5.0], 90))
    assert s["within_tolerance"] == pytest.approx(2 / 3)  # 1 and 3 px within 4, 5 px not
    assert s["median_crop_px"] == pytest.approx(1.5)
    assert s["per_keypoint"]["corner4"]["detection_rate"] == 0.0
    assert s["per_keypoint"]["corner1"]["detection_rate"] == 1.0
    assert s["n_hidden"] == 0


def test_an_occluded_keypoint_is_a_false_detection_not_an_error():
    labels, truth = _labels(vis=(2, 2, 1, 0))
    kps = _detected(truth, {n: (40.0, 0.0) if n == "corner3" else (2.0, 0.0) for n in TOWEL})
    s = ks.score([ks.match(kps, labels, "towel")])
    assert s["n_visible"] == 2 and s["detection_rate"] == 1.0
    assert s["max_px"] == pytest.approx(2.0)  # the 40 px answer on the occluded corner is not scored as error
    assert (s["n_hidden"], s["n_hidden_detected"]) == (2, 2)


def test_no_detection_at_all_scores_zero_detected_and_no_error():
    labels, _ = _labels()
    s = ks.score([ks.match(None, labels, "towel")])
    assert s["detection_rate"] == 0.0 and s["median_px"] is None and s["within_tolerance"] is None


def test_labels_must_name_the_garments_keypoints():
    labels, _ = _labels()
    with pytest.raises(ValueError):
        ks.match(None, labels[:3], "towel")


def test_each_garment_has_one_training_size_and_three_outside_it():
    cases = ks.size_cases()
    for kind in ("towel", "tshirt"):
        mine = [c for c in cases if c.kind == kind]
        assert [c.role for c in mine] == ["training", "smaller", "larger", "proportion"]
        training = ks.training_specs(kind)
        assert mine[0].spec in training and ks.outside_training(mine[0].spec) == []
        for c in mine[1:]:
            assert c.spec not in training
            assert ks.outside_training(c.spec), f"{kind} {c.role} lies inside every training range"


def test_every_size_fits_the_cell():
    for c in ks.size_cases():
        assert ks.workspace(c.spec).misfit(c.spec) is None, f"{c.kind} {c.role} {ks.size_text(c.spec)}"


def test_the_size_roles_leave_the_training_ranges_the_way_they_say():
    cases = {(c.kind, c.role): c.spec for c in ks.size_cases()}
    for kind in ("towel", "tshirt"):
        assert all(" outside " in r and "proportion" not in r for r in ks.outside_training(cases[kind, "smaller"]))
        assert all("proportion" not in r for r in ks.outside_training(cases[kind, "larger"]))
        assert [r.split()[0] for r in ks.outside_training(cases[kind, "proportion"])] == ["proportion"]


def test_outside_training_sees_a_towel_at_any_rotation():
    # the dataset renders every towel through 180 deg, so a towel turned on its side is the same shape
    assert ks.outside_training(TowelSpec(width_m=0.383, height_m=0.522)) == []
    assert ks.outside_training(TowelSpec(width_m=0.2, height_m=0.6)) != []
