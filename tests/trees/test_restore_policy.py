"""trees.policy with the registered flat template: Eq. 3 yields to a quasi-static restore when the
body lies in place and a part does not, and a part lying over the body is dragged, not placed."""
import numpy as np
import py_trees
import pytest

from perception.grasping.restore import RestoreConfig
from perception.keypoints.base import KeypointSet
from perception.registration import FlatTemplate, mask_points_m
from perception.synthetic import GarmentOutline, overhead_camera, render_flat_frame, towel_outline
from trees.config import BodyInPlaceConfig, PrimitivePolicyConfig
from trees.keys import OBS_COVERAGE_KEY, OBS_FRAME_KEY, OBS_KEYPOINTS_KEY, OBS_MASK_KEY, PRIMITIVE_KEY
from trees.policy import ChoosePrimitive

W, H = 0.25, 0.2


def _towel_scene(folded: bool):
    cam = overhead_camera()
    flat_frame = render_flat_frame(cam, [towel_outline()])
    flat_mask = flat_frame.rgb[..., 0] > 150
    template = FlatTemplate("towel", {}, outline_m=mask_points_m(flat_mask, cam))
    if not folded:
        return render_flat_frame(cam, [towel_outline().placed(0.3)]), template
    # a third of the towel folded back over the rest along a line parallel to its short side
    fold_x = W - 0.17
    rest = np.array([[-W, H], [fold_x, H], [fold_x, -H], [-W, -H]])
    flap = np.array([[fold_x - 0.17, H], [fold_x, H], [fold_x, -H], [fold_x - 0.17, -H]])
    return render_flat_frame(cam, [GarmentOutline("towel", rest), GarmentOutline("towel", flap)]), template


ON = BodyInPlaceConfig(enabled=True)
# the scene's towel is folded by a third (IoU ~0.67): below the default bar of a nearly flat cloth
LOOSE = RestoreConfig(min_outline_iou=0.5, fabrics=("towel", "tshirt"))


def _choose(frame, template, coverage, rng_seed=0, body_cfg=ON, restore=LOOSE):
    py_trees.blackboard.Blackboard.clear()
    bb = py_trees.blackboard.Client(name="test")
    for k in (OBS_COVERAGE_KEY, OBS_KEYPOINTS_KEY, OBS_FRAME_KEY, OBS_MASK_KEY):
        bb.register_key(k, access=py_trees.common.Access.WRITE)
    bb.set(OBS_COVERAGE_KEY, coverage)
    bb.set(OBS_KEYPOINTS_KEY, KeypointSet("towel", ()))
    bb.set(OBS_FRAME_KEY, frame)
    bb.set(OBS_MASK_KEY, frame.rgb[..., 0] > 150)
    leaf = ChoosePrimitive("choose", (), np.random.default_rng(rng_seed), PrimitivePolicyConfig(),
                           body_in_place=body_cfg, restore=restore)
    leaf.setup(flat_template=template)
    leaf.tick_once()
    assert leaf.status == py_trees.common.Status.SUCCESS
    return py_trees.blackboard.Blackboard.get(PRIMITIVE_KEY)


def test_a_folded_towel_below_s1_gets_a_restore_drag_not_the_eq3_fling():
    frame, template = _towel_scene(folded=True)
    choice = _choose(frame, template, coverage=0.6)  # Eq. 3 draws a fling with P = 0.99 here
    assert choice.body_in_place and choice.primitive == "pick_drag" and choice.restore_drag


def test_without_the_override_eq3_flings_the_same_towel():
    frame, template = _towel_scene(folded=True)
    choice = _choose(frame, template, coverage=0.6, body_cfg=BodyInPlaceConfig())  # the default: off
    assert choice.primitive == "fling" and not choice.body_in_place


def test_a_flat_towel_has_nothing_to_restore_so_eq3_decides():
    frame, template = _towel_scene(folded=False)
    choice = _choose(frame, template, coverage=0.6)
    assert choice.primitive == "fling" and not choice.body_in_place and not choice.restore_drag


def test_no_template_no_override():
    frame, _ = _towel_scene(folded=True)
    choice = _choose(frame, None, coverage=0.6)
    assert choice.primitive == "fling"


def test_body_in_place_config_is_validated():
    with pytest.raises(Exception):
        BodyInPlaceConfig(min_outline_iou=1.5)
    with pytest.raises(Exception):
        BodyInPlaceConfig(max_restores_in_row=0)


def test_a_restore_choice_without_a_valid_restore_candidate_goes_back_to_eq3():
    from dataclasses import replace as dc_replace

    from trees.grasps import ChooseGrasps
    from trees.keys import CANDIDATES_KEY
    from trees.policy import PrimitiveChoice

    class _Outline:
        name = "outline"

        def candidates(self, frame, mask, primitive, keypoints=None, k=5):
            from perception.grasping.base import GraspAction
            return [GraspAction(primitive, (320.0, 240.0), 0.0, 40.0 if primitive == "pick_place" else 120.0)]

    frame, template = _towel_scene(folded=False)  # nothing misplaced: the restore proposes nothing
    py_trees.blackboard.Blackboard.clear()
    bb = py_trees.blackboard.Client(name="t")
    for k in (OBS_COVERAGE_KEY, OBS_KEYPOINTS_KEY, OBS_FRAME_KEY, OBS_MASK_KEY, PRIMITIVE_KEY):
        bb.register_key(k, access=py_trees.common.Access.WRITE)
    bb.set(OBS_FRAME_KEY, frame)
    bb.set(OBS_MASK_KEY, frame.rgb[..., 0] > 150)
    bb.set(OBS_KEYPOINTS_KEY, KeypointSet("towel", ()))
    bb.set(OBS_COVERAGE_KEY, 0.6)
    drawn = PrimitiveChoice("pick_drag", 0.6, 0.99, body_in_place=True, restore_drag=True)
    bb.set(PRIMITIVE_KEY, drawn)
    leaf = ChooseGrasps("grasps", _Outline(), k=3, restore_config=LOOSE)
    leaf.setup(flat_template=template)
    leaf.tick_once()
    got = py_trees.blackboard.Blackboard.get(PRIMITIVE_KEY)
    assert got.primitive == "fling" and got.fallback_from == "pick_drag"
    assert [a.primitive for a in py_trees.blackboard.Blackboard.get(CANDIDATES_KEY)] == ["fling"]
    # a plain Eq. 4 drag (not the restore's) keeps the outline policy's drags
    bb.set(PRIMITIVE_KEY, dc_replace(drawn, body_in_place=False, restore_drag=False))
    leaf.tick_once()
    assert py_trees.blackboard.Blackboard.get(PRIMITIVE_KEY).primitive == "pick_drag"


def _rec(source, before, primitive="pick_drag"):
    from trees.episode import ActionRecord
    return ActionRecord(1, True, "unfold", primitive, None, "", before, 1, True, "", 1.0, 0.0, source=source)


def test_a_restore_that_lost_coverage_sits_out_the_next_actions():
    from trees.grasps import restore_cooling

    cfg = RestoreConfig(max_loss=0.01, cooldown_actions=2)
    assert not restore_cooling([_rec("restore", 0.60)], 0.62, cfg)  # it gained
    assert restore_cooling([_rec("restore", 0.60)], 0.55, cfg)  # it lost 0.05
    assert not restore_cooling([_rec("", 0.60)], 0.55, cfg)  # a loss, but not the restore's
    # two actions later the restore may try again
    log = [_rec("restore", 0.60), _rec("", 0.55, "fling"), _rec("", 0.65, "fling")]
    assert not restore_cooling(log, 0.66, cfg)
    assert restore_cooling(log[:2], 0.65, cfg)


def test_while_cooling_a_folded_towel_gets_eq3s_fling_back():
    frame, template = _towel_scene(folded=True)
    py_trees.blackboard.Blackboard.clear()
    from trees.keys import ACTION_LOG_KEY
    bb = py_trees.blackboard.Client(name="log")
    bb.register_key(ACTION_LOG_KEY, access=py_trees.common.Access.WRITE)

    def choose_with_log():
        bb.set(ACTION_LOG_KEY, (_rec("restore", 0.70),))
        b2 = py_trees.blackboard.Client(name="test")
        for k in (OBS_COVERAGE_KEY, OBS_KEYPOINTS_KEY, OBS_FRAME_KEY, OBS_MASK_KEY):
            b2.register_key(k, access=py_trees.common.Access.WRITE)
        b2.set(OBS_COVERAGE_KEY, 0.6)
        b2.set(OBS_KEYPOINTS_KEY, KeypointSet("towel", ()))
        b2.set(OBS_FRAME_KEY, frame)
        b2.set(OBS_MASK_KEY, frame.rgb[..., 0] > 150)
        leaf = ChoosePrimitive("choose", (), np.random.default_rng(0), PrimitivePolicyConfig(),
                               body_in_place=ON, restore=LOOSE)
        leaf.setup(flat_template=template)
        leaf.tick_once()
        return py_trees.blackboard.Blackboard.get(PRIMITIVE_KEY)
    choice = choose_with_log()  # the last restore went 0.70 -> 0.60
    assert choice.primitive == "fling" and not choice.body_in_place


def test_by_default_the_restore_leaves_a_cloth_this_far_from_flat_alone():
    frame, template = _towel_scene(folded=True)
    choice = _choose(frame, template, coverage=0.6, restore=RestoreConfig(fabrics=("towel",)))
    assert choice.primitive == "fling" and not choice.restore_drag


def test_by_default_the_restore_leaves_the_towel_alone():
    frame, template = _towel_scene(folded=True)
    choice = _choose(frame, template, coverage=0.6, restore=RestoreConfig(min_outline_iou=0.5))
    assert choice.primitive == "fling" and not choice.restore_drag
