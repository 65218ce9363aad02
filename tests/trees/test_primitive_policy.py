import numpy as np
import py_trees
import pytest

from fakes import keypoint_set, flat_tshirt_uv, overhead_camera
from kinematics.errors import ConfigError, PerceptionError
from trees.config import PrimitivePolicyConfig, SameSidePair, StallEscapeConfig, tshirt_same_side_pairs
from trees.episode import ActionRecord
from trees.keys import OBS_COVERAGE_KEY, OBS_FRAME_KEY, OBS_KEYPOINTS_KEY, PRIMITIVE_KEY
from trees.policy import (ChoosePrimitive, SameSideMeasure, choose_primitive, fling_probability,
                          quasi_static_primitive, same_side_measures, stalled)

CFG = PrimitivePolicyConfig()
N = 10_000


def eq3(c, s1=0.65, s2=0.8):
    # Eq. 3 written out independently of the implementation.
    return 0.99 if c <= s1 else (s2 - c if c < s2 else 0.01)


@pytest.mark.parametrize("c", [0.0, 0.3, 0.65, 0.650001, 0.7, 0.79, 0.8, 0.9, 1.2])
def test_fling_probability_is_eq3(c):
    assert fling_probability(c, CFG) == pytest.approx(eq3(c))


def test_fling_probability_rejects_bad_coverage():
    for bad in (float("nan"), -0.1, float("inf")):
        with pytest.raises(PerceptionError):
            fling_probability(bad, CFG)


def test_thresholds_validated():
    with pytest.raises(ConfigError):
        PrimitivePolicyConfig(s1=0.8, s2=0.65)
    with pytest.raises(ConfigError):
        PrimitivePolicyConfig(s1=-0.1)


def _shirt(uv_overrides=None, hide=()):
    uv = dict(flat_tshirt_uv(), **(uv_overrides or {}))
    for k in hide:
        uv.pop(k)
    return keypoint_set("tshirt", uv)


CAM = overhead_camera()  # 50 px per metre on the table: 1 m below a 50 px focal length


def _pairs(d0_m):
    return tshirt_same_side_pairs(d0_m)


def _frequencies(c, keypoints, pairs, seed=1):
    rng = np.random.default_rng(seed)
    counts = {"fling": 0, "pick_place": 0, "pick_drag": 0}
    for _ in range(N):
        counts[choose_primitive(c, keypoints, CAM, pairs, rng, CFG).primitive] += 1
    return {k: v / N for k, v in counts.items()}


# Flat shirt keypoints: left shoulder (22, 12) -> left sleeve (8, 22): 17.2 px = 0.344 m.
FLAT_D_M = float(np.hypot(14, 10) / 50)


@pytest.mark.parametrize("c", [0.3, 0.7, 0.9])
def test_eq3_eq4_frequencies_sleeve_shortened(c):
    # d_ss = 0.344 m < d0 = 0.40 m on both sides: every quasi-static draw must be pick & drag.
    f = _frequencies(c, _shirt(), _pairs(0.40))
    p = eq3(c)
    assert abs(f["fling"] - p) < 0.01
    assert abs(f["pick_drag"] - (1 - p)) < 0.01
    assert f["pick_place"] == 0


@pytest.mark.parametrize("c", [0.3, 0.7, 0.9])
def test_eq3_eq4_frequencies_sleeve_at_flat_length(c):
    # d_ss equal to d0 is not "below d0": pick & place.
    f = _frequencies(c, _shirt(), _pairs(FLAT_D_M))
    p = eq3(c)
    assert abs(f["fling"] - p) < 0.01
    assert abs(f["pick_place"] - (1 - p)) < 0.01
    assert f["pick_drag"] == 0


def test_eq4_reads_d_ss_below_d0_with_a_tolerance_by_default():
    # d_ss = 0.95 d0 on both sides: shortened by the paper's rule as written, not by ours (0.9 d0).
    pairs = _pairs(FLAT_D_M / 0.95)
    paper = PrimitivePolicyConfig(drag_below_ratio=1.0)
    rng = np.random.default_rng(0)
    assert choose_primitive(0.85, _shirt(), CAM, pairs, rng, paper).primitive == "pick_drag"
    assert choose_primitive(0.85, _shirt(), CAM, pairs, rng, CFG).primitive == "pick_place"
    assert quasi_static_primitive((SameSideMeasure("left", 0.89, 1.0),), 0.9)[0] == "pick_drag"
    assert quasi_static_primitive((SameSideMeasure("left", 0.91, 1.0),), 0.9) == ("pick_place", None)


@pytest.mark.parametrize("bad", [0.0, -0.5, 1.2, float("nan")])
def test_drag_below_ratio_is_validated(bad):
    with pytest.raises(ConfigError):
        PrimitivePolicyConfig(drag_below_ratio=bad)


@pytest.mark.parametrize("c", [0.3, 0.7, 0.9])
def test_eq4_needs_both_same_side_keypoints(c):
    # Sleeves hidden on both sides: K_ss false -> pick & place even though d0 is large.
    f = _frequencies(c, _shirt(hide=("left_sleeve", "right_sleeve")), _pairs(1.0))
    assert f["pick_drag"] == 0
    assert abs(f["pick_place"] - (1 - eq3(c))) < 0.01


def test_same_seed_same_draws_different_seed_differs():
    kp = _shirt()

    def draws(seed):
        rng = np.random.default_rng(seed)
        return [choose_primitive(0.72, kp, CAM, _pairs(0.4), rng, CFG).primitive for _ in range(200)]

    assert draws(5) == draws(5)
    assert draws(5) != draws(6)


def test_distance_is_measured_on_the_table_in_metres():
    m = same_side_measures(_shirt(), CAM, _pairs(0.4))
    assert [x.side for x in m] == ["left", "right"]
    assert m[0].distance_m == pytest.approx(FLAT_D_M, rel=1e-9)


def test_drag_side_is_the_most_shortened():
    # Pull the right sleeve toward its shoulder: right ratio smaller than left.
    kp = _shirt({"right_sleeve": (46.0, 16.0)})
    primitive, side = quasi_static_primitive(same_side_measures(kp, CAM, _pairs(0.4)))
    assert (primitive, side.side) == ("pick_drag", "right")
    assert quasi_static_primitive((SameSideMeasure("left", 0.5, 0.4),)) == ("pick_place", None)


def test_choose_primitive_leaf_writes_choice():
    bb = py_trees.blackboard.Client(name="test")
    for k in (OBS_COVERAGE_KEY, OBS_KEYPOINTS_KEY, OBS_FRAME_KEY):
        bb.register_key(k, access=py_trees.common.Access.WRITE)

    class _Frame:
        camera = CAM

    bb.set(OBS_COVERAGE_KEY, 0.95)
    bb.set(OBS_KEYPOINTS_KEY, _shirt())
    bb.set(OBS_FRAME_KEY, _Frame())
    leaf = ChoosePrimitive("choose", _pairs(0.4), np.random.default_rng(0), CFG)
    leaf.tick_once()
    assert leaf.status == py_trees.common.Status.SUCCESS
    choice = py_trees.blackboard.Blackboard.get(PRIMITIVE_KEY)
    assert choice.fling_probability == pytest.approx(0.01)
    assert choice.primitive in ("fling", "pick_drag")


def test_d0_must_be_positive():
    with pytest.raises(ConfigError):
        SameSidePair("left", "left_shoulder", "left_sleeve", 0.0)


@pytest.mark.parametrize("mode,expected", [("fling", {"fling"}), ("pp", {"pick_place"}), ("pd", {"pick_drag"})])
def test_single_primitive_baselines(mode, expected):
    cfg = PrimitivePolicyConfig(mode=mode)
    rng = np.random.default_rng(0)
    got = {choose_primitive(c, _shirt(), CAM, _pairs(0.4), rng, cfg).primitive for c in (0.1, 0.7, 0.95)
           for _ in range(50)}
    assert got == expected


def test_quasi_static_baseline_is_eq4_alone():
    cfg = PrimitivePolicyConfig(mode="pp+pd")
    rng = np.random.default_rng(0)
    assert {choose_primitive(0.1, _shirt(), CAM, _pairs(0.4), rng, cfg).primitive for _ in range(100)} == {"pick_drag"}
    assert {choose_primitive(0.1, _shirt(), CAM, _pairs(0.3), rng, cfg).primitive for _ in range(100)} == {"pick_place"}


def test_unknown_policy_mode():
    with pytest.raises(ConfigError, match="unknown policy"):
        PrimitivePolicyConfig(mode="sock")


def _record(primitive, before, executed=True, phase="unfold"):
    return ActionRecord(1, executed, phase, primitive, None, "", before, 0, True, "", 1.0, 0.0)


def test_stalled_needs_a_window_of_quasi_static_actions_without_gain():
    cfg = StallEscapeConfig(window=3, min_gain=0.03)
    pp = [_record("pick_place", c) for c in (0.70, 0.71, 0.715)]
    assert stalled(pp, 0.72, cfg)  # +0.02 over three pulls
    assert not stalled(pp, 0.73, cfg)  # +0.03 is progress
    assert not stalled(pp[1:], 0.70, cfg)  # only two so far
    assert not stalled([pp[0], _record("fling", 0.71), pp[2]], 0.70, cfg)
    # Unexecuted (refused) attempts and fold actions are not in the window.
    assert stalled(pp + [_record("pick_place", 0.72, executed=False), _record("fold", 0.72, phase="fold")], 0.72, cfg)


def test_stall_escape_config_validated():
    with pytest.raises(ConfigError, match="window"):
        StallEscapeConfig(window=0)
    with pytest.raises(ConfigError, match="unknown fabrics"):
        StallEscapeConfig(fabrics=("sock",))
