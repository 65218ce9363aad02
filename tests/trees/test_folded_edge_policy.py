"""trees.policy and trees.grasps with a towel whose short edge lies folded back: Eq. 3's pick &
place yields to a fling by a short edge, the edge the last fling held first, and the override
stands down after max_flings_in_row flings."""
import numpy as np
import py_trees

from perception.grasping.base import GraspAction
from perception.grasping.folded_edge import FoldedEdgeConfig
from perception.keypoints.base import KeypointSet
from perception.registration import FlatTemplate, mask_points_m
from perception.synthetic import GarmentOutline, overhead_camera, render_flat_frame, towel_outline
from skills.params import LineGraspParams
from trees.config import PrimitivePolicyConfig
from trees.episode import ActionRecord
from trees.grasps import ChooseGrasps
from trees.keys import (ACTION_LOG_KEY, CANDIDATES_KEY, OBS_COVERAGE_KEY, OBS_FRAME_KEY, OBS_KEYPOINTS_KEY,
                        OBS_MASK_KEY, PRIMITIVE_KEY)
from trees.policy import ChoosePrimitive, PrimitiveChoice

W, H = 0.25, 0.2


def _rect(x0, x1, y0, y1):
    return GarmentOutline("towel", np.array([[x0, y1], [x1, y1], [x1, y0], [x0, y0]]))


def _scene(folded: bool):
    cam = overhead_camera()
    flat = render_flat_frame(cam, [towel_outline()])
    template = FlatTemplate("towel", {}, outline_m=mask_points_m(flat.rgb[..., 0] > 150, cam))
    layers = [_rect(-W, W - 0.05, -H, H), _rect(W - 0.1, W - 0.05, -H, H)] if folded else [towel_outline()]
    return render_flat_frame(cam, layers), template, cam


def _fling_record(index, centre_px):
    return ActionRecord(index, True, "unfold", "fling", LineGraspParams(centre_px, np.pi / 2, 200.0), "", 0.88,
                        index, True, "", 15.0, 15.0 * index)


def _board(frame, coverage, log=()):
    py_trees.blackboard.Blackboard.clear()
    bb = py_trees.blackboard.Client(name="test")
    for k in (OBS_COVERAGE_KEY, OBS_KEYPOINTS_KEY, OBS_FRAME_KEY, OBS_MASK_KEY, ACTION_LOG_KEY, PRIMITIVE_KEY):
        bb.register_key(k, access=py_trees.common.Access.WRITE)
    bb.set(OBS_COVERAGE_KEY, coverage)
    bb.set(OBS_KEYPOINTS_KEY, KeypointSet("towel", ()))
    bb.set(OBS_FRAME_KEY, frame)
    bb.set(OBS_MASK_KEY, frame.rgb[..., 0] > 150)
    bb.set(ACTION_LOG_KEY, tuple(log))
    return bb


def _choose(frame, template, coverage=0.9, log=(), folded_edge=FoldedEdgeConfig()):
    _board(frame, coverage, log)
    leaf = ChoosePrimitive("choose", (), np.random.default_rng(0), PrimitivePolicyConfig(), folded_edge=folded_edge)
    leaf.setup(flat_template=template)
    leaf.tick_once()
    assert leaf.status == py_trees.common.Status.SUCCESS
    return py_trees.blackboard.Blackboard.get(PRIMITIVE_KEY)


def test_a_folded_short_edge_above_s2_is_flung_not_pulled():
    frame, template, _ = _scene(folded=True)
    choice = _choose(frame, template)  # Eq. 3 draws a fling with P = 0.01 here
    assert choice.primitive == "fling" and choice.folded_edge and choice.fling_probability < 0.05
    assert _choose(frame, template, folded_edge=None).primitive == "pick_place"


def test_a_flat_towel_keeps_eq3s_choice():
    frame, template, _ = _scene(folded=False)
    assert _choose(frame, template).primitive == "pick_place"


def test_the_override_stands_down_after_max_flings_in_row():
    frame, template, _ = _scene(folded=True)
    two = [_fling_record(1, (200.0, 240.0)), _fling_record(2, (420.0, 240.0))]
    assert _choose(frame, template, log=two[1:]).folded_edge
    choice = _choose(frame, template, log=two)
    assert choice.primitive == "pick_place" and not choice.folded_edge


def test_grasps_put_the_short_edge_the_last_fling_held_first():
    class _Outline:
        name = "outline"

        def candidates(self, frame, mask, primitive, keypoints=None, k=5):
            return [GraspAction(primitive, (320.0, 240.0), 0.0, 120.0, value=5.0)]

    frame, template, cam = _scene(folded=True)
    edges = {"unfolded": cam.project([[-W, 0.0, 0.0]])[0], "fold line": cam.project([[W - 0.05, 0.0, 0.0]])[0]}
    for name, held in edges.items():
        bb = _board(frame, 0.9, [_fling_record(1, tuple(map(float, held)))])
        bb.set(PRIMITIVE_KEY, PrimitiveChoice("fling", 0.9, 0.0, folded_edge=True))
        leaf = ChooseGrasps("grasps", _Outline(), k=3, folded_edge=FoldedEdgeConfig())
        leaf.setup(flat_template=template)
        leaf.tick_once()
        got = py_trees.blackboard.Blackboard.get(CANDIDATES_KEY)
        assert len(got) == 3 and got[2].center_px == (320.0, 240.0), name  # the outline policy's last
        assert np.linalg.norm(np.array(got[0].center_px) - held) < 10, name
