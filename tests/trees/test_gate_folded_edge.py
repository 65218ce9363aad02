"""The unfold gate holds shut on a towel whose outline shows a strip folded back, for at most
``FoldedEdgeConfig.gate_holds`` observations, and opens on a flat one."""
import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from perception.grasping.folded_edge import FoldedEdgeConfig
from perception.keypoints.base import KEYPOINT_NAMES, Keypoint, KeypointSet
from perception.registration import FlatTemplate, mask_points_m
from perception.synthetic import GarmentOutline, overhead_camera, render_flat_frame, towel_outline
from trees.gate import Unfolded
from trees.keys import OBS_COUNT_KEY, OBS_COVERAGE_KEY, OBS_FRAME_KEY, OBS_KEYPOINTS_KEY, OBS_MASK_KEY

W, H = 0.25, 0.2
BB = py_trees.blackboard.Blackboard
CORNERS = tuple(KEYPOINT_NAMES["towel"])


@pytest.fixture(autouse=True)
def _clean_blackboard():
    BB.clear()
    yield
    BB.clear()


def _observe(cam, outline, count):
    frame = render_flat_frame(cam, [outline])
    uv = cam.project([[-W, H, 0.0], [W, H, 0.0], [W, -H, 0.0], [-W, -H, 0.0]])
    BB.set(OBS_FRAME_KEY, frame)
    BB.set(OBS_MASK_KEY, frame.rgb[..., 0] > 150)
    BB.set(OBS_COVERAGE_KEY, 0.95)
    BB.set(OBS_KEYPOINTS_KEY, KeypointSet("towel", tuple(Keypoint(n, tuple(map(float, p)), 1.0, True)
                                                         for n, p in zip(CORNERS, uv))))
    BB.set(OBS_COUNT_KEY, count)


def _gate(cam, config=FoldedEdgeConfig(gate_holds=2)):
    flat = render_flat_frame(cam, [towel_outline()])
    gate = Unfolded("gate", s2=0.8, needed=CORNERS, folded_edge=config)
    gate.setup(flat_template=FlatTemplate("towel", {}, outline_m=mask_points_m(flat.rgb[..., 0] > 150, cam)))
    return gate


def _tick(gate):
    gate.tick_once()
    return gate.status


def _partial_strip():
    return GarmentOutline("towel", np.array([[-W, H], [W, H], [W, -H], [-W + 0.3, -H], [-W, -H + 0.05]]))


def test_a_strip_holds_the_gate_for_gate_holds_observations_then_it_opens():
    cam = overhead_camera()
    gate = _gate(cam)
    for count, expected in ((1, Status.FAILURE), (1, Status.FAILURE), (2, Status.FAILURE), (3, Status.SUCCESS)):
        _observe(cam, _partial_strip(), count)
        assert _tick(gate) == expected, count
    assert "folded back" not in gate.feedback_message


def test_a_flat_towel_opens_the_gate_and_holds_are_off_by_default():
    cam = overhead_camera()
    _observe(cam, towel_outline(), 1)
    assert _tick(_gate(cam)) == Status.SUCCESS
    _observe(cam, _partial_strip(), 1)
    assert _tick(_gate(cam, FoldedEdgeConfig())) == Status.SUCCESS
    gate = _gate(cam)
    assert _tick(gate) == Status.FAILURE and "an edge lies folded back" in gate.feedback_message
