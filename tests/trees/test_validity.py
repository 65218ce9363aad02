import numpy as np
import py_trees
import pytest

from kinematics.camera import PinholeCamera, RGBDFrame
from kinematics.errors import ConfigError
from perception.grasping.base import GraspAction
from trees.grasps import ChooseGrasps, UseCandidate
from trees.keys import (CANDIDATES_KEY, FAILURE_REASON_KEY, INVALID_KEY, OBS_FRAME_KEY, OBS_KEYPOINTS_KEY,
                        OBS_MASK_KEY, PRIMITIVE_KEY)
from trees.policy import PrimitiveChoice
from trees.validity import ActionValidity, ActionValidityConfig, filter_valid

W, H, F, CAM_Z = 640, 480, 400.0, 1.0  # the image spans +-0.8 m in x, +-0.6 m in y
BASES = {"left": np.array([-0.6, 0.0, 0.0]), "right": np.array([0.6, 0.0, 0.0])}


def camera() -> PinholeCamera:
    m = np.eye(4)
    m[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
    m[2, 3] = CAM_Z
    return PinholeCamera(W, H, F, F, W / 2, H / 2, m)


def px(x_m: float, y_m: float) -> tuple[float, float]:
    return (W / 2 + F * x_m / CAM_Z, H / 2 - F * y_m / CAM_Z)


def cloth(x0, x1, y0, y1):
    """A flat 1 cm thick rectangle of cloth on the table, in world metres."""
    cam = camera()
    (u0, v1), (u1, v0) = px(x0, y0), px(x1, y1)
    mask = np.zeros((H, W), bool)
    mask[int(round(v0)):int(round(v1)), int(round(u0)):int(round(u1))] = True
    depth = np.full((H, W), CAM_Z)
    depth[mask] = CAM_Z - 0.01
    return RGBDFrame(np.zeros((H, W, 3), np.uint8), depth, cam), mask


def fling_along_x(center_m=(0.0, 0.0)):
    return GraspAction("fling", px(*center_m), 0.0, None)


V = ActionValidity(BASES)


def test_fling_across_a_wide_cloth_is_valid():
    frame, mask = cloth(-0.25, 0.25, -0.2, 0.2)
    assert V.check(frame, mask, fling_along_x()).valid


def test_fling_on_a_narrow_strip_is_refused_for_clearance():
    # 10 cm across: the two grasps (mask extremes) are closer than the arms can be.
    frame, mask = cloth(-0.05, 0.05, -0.2, 0.2)
    verdict = V.check(frame, mask, fling_along_x())
    assert not verdict.valid and "apart" in verdict.reason


def test_default_separation_follows_the_fact_sheet():
    # Gen3 wrist and gripper housings (Kinova's URDF): 0.15-0.2 m between grasps with the +-90 deg wrist constraint.
    assert 0.15 <= ActionValidityConfig().min_separation_m <= 0.2


def test_grasp_outside_the_reach_ring_is_refused():
    # cloth far from both bases along y: its extremes on an x line are > 0.72 m from either base
    frame, mask = cloth(-0.15, 0.15, 0.55, 0.58)  # extremes hypot(0.45, 0.565) = 0.72 m from a base
    verdict = V.check(frame, mask, fling_along_x((0.0, 0.565)))
    assert not verdict.valid and "base" in verdict.reason


def test_grasp_inside_the_inner_ring_is_refused():
    # one extreme 0.1 m from the right base (inside the J4 limit)
    frame, mask = cloth(0.0, 0.5, -0.1, 0.1)
    verdict = V.check(frame, mask, fling_along_x((0.25, 0.0)))
    assert not verdict.valid and "right base" in verdict.reason


def test_margin_moves_the_ring_edge():
    frame, mask = cloth(-0.2, 0.2, 0.45, 0.5)  # extremes ~0.62 m from the bases
    loose = ActionValidity(BASES, ActionValidityConfig(reach_margin_m=0.0))
    tight = ActionValidity(BASES, ActionValidityConfig(reach_margin_m=0.15))
    a = fling_along_x((0.0, 0.475))
    assert loose.check(frame, mask, a).valid
    assert not tight.check(frame, mask, a).valid


def test_line_grasp_off_the_cloth_is_refused():
    frame, mask = cloth(-0.25, 0.25, -0.2, 0.2)
    # an explicit width reaching past the cloth's end
    a = GraspAction("pick_drag", px(0.0, 0.0), 0.0, F * 0.7)
    verdict = V.check(frame, mask, a)
    assert not verdict.valid and "off the cloth" in verdict.reason


def test_pick_place_needs_pick_on_cloth_and_both_points_in_one_reach():
    frame, mask = cloth(-0.25, 0.25, -0.2, 0.2)
    ok = GraspAction("pick_place", px(0.2, 0.0), 0.0, F * 0.1)  # pick (0.2, 0) -> place (0.3, 0)
    assert V.check(frame, mask, ok).valid
    off = GraspAction("pick_place", px(0.4, 0.0), 0.0, F * 0.05)
    assert "off the cloth" in V.check(frame, mask, off).reason
    # place 0.4 m further in y from a pick at the cloth's top edge: (0, 0.58) is beyond both rings
    far = GraspAction("pick_place", px(0.0, 0.18), -np.pi / 2, F * 0.4)
    verdict = V.check(frame, mask, far)
    assert not verdict.valid and "place" in verdict.reason


def test_bad_config_and_bases_raise():
    with pytest.raises(ConfigError):
        ActionValidityConfig(reach_inner_m=0.5, reach_outer_m=0.5)
    with pytest.raises(ConfigError):
        ActionValidityConfig(min_separation_m=-0.1)
    with pytest.raises(ConfigError):
        ActionValidity({"left": BASES["left"]})
    with pytest.raises(ConfigError):
        ActionValidity({"left": [0, 0], "right": BASES["right"]})


def test_filter_keeps_best_first_valid_and_reports_rejects():
    frame, mask = cloth(-0.25, 0.25, -0.2, 0.2)
    bad = GraspAction("pick_drag", px(0.0, 0.0), 0.0, F * 0.7, value=3.0)
    good = [GraspAction("pick_drag", px(0.0, y), 0.0, F * 0.4, value=2.0 - y) for y in (0.0, 0.05, 0.1)]
    kept, reasons = filter_valid(V, frame, mask, [bad, *good], k=2)
    assert kept == good[:2]
    assert len(reasons) == 1 and "off the cloth" in reasons[0]


class ListPolicy:
    name = "list"

    def __init__(self, actions):
        self.actions = actions
        self.asked_k = []

    def candidates(self, frame, mask, primitive, keypoints=None, k=5):
        self.asked_k.append(k)
        return [a for a in self.actions if a.primitive == primitive][:k]


def _run_choose(policy, k, oversample):
    frame, mask = cloth(-0.25, 0.25, -0.2, 0.2)
    bb = py_trees.blackboard.Client(name="test")
    for key in (OBS_FRAME_KEY, OBS_MASK_KEY, OBS_KEYPOINTS_KEY, PRIMITIVE_KEY):
        bb.register_key(key, access=py_trees.common.Access.WRITE)
    bb.set(OBS_FRAME_KEY, frame)
    bb.set(OBS_MASK_KEY, mask)
    bb.set(OBS_KEYPOINTS_KEY, None)
    bb.set(PRIMITIVE_KEY, PrimitiveChoice("fling", 0.3, 0.99))
    choose = ChooseGrasps(name="choose", policy=policy, k=k, oversample=oversample,
                          validity_config=ActionValidityConfig())
    choose.setup(dual_arm=_FakeDualArm())
    use = UseCandidate(name="use")
    root = py_trees.composites.Sequence(name="s", memory=True, children=[choose, use])
    root.tick_once()
    reader = py_trees.blackboard.Client(name="reader")
    for key in (CANDIDATES_KEY, INVALID_KEY, FAILURE_REASON_KEY):
        reader.register_key(key, access=py_trees.common.Access.READ)
    return root, reader, policy


class _FakeDualArm:
    class _P:
        def __init__(self, p):
            self.position_m = p

    def base_pose(self, arm):
        return self._P(BASES[arm])


def test_choose_grasps_oversamples_and_keeps_only_valid():
    narrow = [GraspAction("fling", px(0.0, 0.0), 0.0, F * 0.08, value=5.0 - i) for i in range(3)]
    wide = [GraspAction("fling", px(0.0, y), 0.0, F * 0.4, value=1.0 - y) for y in (0.0, 0.05)]
    root, reader, policy = _run_choose(ListPolicy(narrow + wide), k=2, oversample=4)
    assert policy.asked_k == [8]
    assert reader.get(CANDIDATES_KEY) == tuple(wide)
    assert "3 invalid" in reader.get(INVALID_KEY)
    assert root.status == py_trees.common.Status.SUCCESS


def test_all_invalid_fails_with_the_reason():
    narrow = [GraspAction("fling", px(0.0, 0.0), 0.0, F * 0.08, value=1.0)]
    root, reader, _ = _run_choose(ListPolicy(narrow), k=2, oversample=4)
    assert root.status == py_trees.common.Status.FAILURE
    assert reader.get(CANDIDATES_KEY) == ()
    assert "no valid fling grasp candidate" in reader.get(FAILURE_REASON_KEY)
    assert "apart" in reader.get(FAILURE_REASON_KEY)


def test_from_dual_arm_uses_the_cell_layout():
    from kinematics.dual_arm import DualArm

    v = ActionValidity.from_dual_arm(DualArm())
    assert v.bases_m["left"][0] == pytest.approx(-0.6, abs=1e-6)
    assert v.bases_m["right"][0] == pytest.approx(0.6, abs=1e-6)


def test_fallback_choice_records_what_was_drawn():
    narrow = [GraspAction("fling", px(0.0, 0.0), 0.0, F * 0.08, value=1.0)]
    pp = [GraspAction("pick_place", px(0.2, 0.0), 0.0, F * 0.1)]
    frame, mask = cloth(-0.25, 0.25, -0.2, 0.2)
    bb = py_trees.blackboard.Client(name="test")
    for key in (OBS_FRAME_KEY, OBS_MASK_KEY, OBS_KEYPOINTS_KEY, PRIMITIVE_KEY):
        bb.register_key(key, access=py_trees.common.Access.WRITE)
    bb.set(OBS_FRAME_KEY, frame)
    bb.set(OBS_MASK_KEY, mask)
    bb.set(OBS_KEYPOINTS_KEY, None)
    bb.set(PRIMITIVE_KEY, PrimitiveChoice("fling", 0.3, 0.99))
    choose = ChooseGrasps(name="choose", policy=ListPolicy(narrow + pp), k=2, oversample=2, validity=V,
                          fallbacks={"fling": ("pick_place",)})
    choose.tick_once()
    assert bb.get(PRIMITIVE_KEY).primitive == "pick_place"
    assert bb.get(PRIMITIVE_KEY).fallback_from == "fling"


def test_two_arm_pick_place_needs_both_picks_on_cloth_each_arm_in_reach_and_the_grippers_apart():
    frame, mask = cloth(-0.25, 0.25, -0.2, 0.2)
    up = -np.pi / 2  # image -v: world +y
    # both ends of the top edge pulled 5 cm out: left arm takes (-0.2, 0.18), right (0.2, 0.18)
    ok = GraspAction("pick_place", px(-0.2, 0.18), up, F * 0.05, pair_px=px(0.2, 0.18))
    assert V.check(frame, mask, ok).valid, V.check(frame, mask, ok).reason
    off = GraspAction("pick_place", px(-0.2, 0.18), up, F * 0.05, pair_px=px(0.3, 0.18))
    assert "second pick" in V.check(frame, mask, off).reason
    close = GraspAction("pick_place", px(-0.05, 0.18), up, F * 0.05, pair_px=px(0.05, 0.18))
    assert "apart" in V.check(frame, mask, close).reason
    # a vertical edge on the left: the right arm would have to reach (-0.2, +-0.15), 0.8 m away
    side = GraspAction("pick_place", px(-0.2, 0.15), np.pi, F * 0.05, pair_px=px(-0.2, -0.15))
    verdict = V.check(frame, mask, side)
    assert not verdict.valid and "right" in verdict.reason


def test_two_arm_pick_place_becomes_two_picks_carried_by_one_offset():
    from trees.grasps import to_skill_params
    a = GraspAction("pick_place", (100.0, 50.0), 0.0, 30.0, pair_px=(300.0, 60.0))
    p = to_skill_params(a)
    assert p.pick_px == (100.0, 50.0) and p.place_px == pytest.approx((130.0, 50.0))
    assert p.pick2_px == (300.0, 60.0) and p.place2_px == pytest.approx((330.0, 60.0))
    assert to_skill_params(GraspAction("pick_place", (100.0, 50.0), 0.0, 30.0)).pick2_px is None
    with pytest.raises(ValueError):
        GraspAction("fling", (100.0, 50.0), 0.0, 30.0, pair_px=(300.0, 60.0))
