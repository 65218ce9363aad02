"""Centre-line flings withheld above a coverage (trees.grasps.LineFlingConfig)."""
import math

import py_trees
import pytest

from kinematics.errors import ConfigError
from perception.grasping.base import GraspAction, is_centre_line_fling
from trees.grasps import ChooseGrasps, LineFlingConfig
from trees.keys import CANDIDATES_KEY, OBS_COVERAGE_KEY, OBS_FRAME_KEY, OBS_KEYPOINTS_KEY, OBS_MASK_KEY, PRIMITIVE_KEY
from trees.policy import PrimitiveChoice
from tests.trees.test_validity import F, V, ListPolicy, cloth, px

LINE = GraspAction("fling", px(0.0, 0.0), 0.0, None, value=2.0)
EDGE = GraspAction("fling", px(0.0, 0.1), 0.0, F * 0.4, value=5.0)
PULL = GraspAction("pick_place", px(0.2, 0.0), 0.0, F * 0.1)


def _choose(actions, coverage, fabric="towel", line_fling=LineFlingConfig()):
    py_trees.blackboard.Blackboard.clear()
    frame, mask = cloth(-0.25, 0.25, -0.2, 0.2)
    bb = py_trees.blackboard.Client(name="test")
    for key in (OBS_FRAME_KEY, OBS_MASK_KEY, OBS_KEYPOINTS_KEY, PRIMITIVE_KEY, OBS_COVERAGE_KEY, CANDIDATES_KEY):
        bb.register_key(key, access=py_trees.common.Access.WRITE)
    bb.set(OBS_FRAME_KEY, frame)
    bb.set(OBS_MASK_KEY, mask)
    bb.set(OBS_KEYPOINTS_KEY, None)
    bb.set(OBS_COVERAGE_KEY, coverage)
    bb.set(PRIMITIVE_KEY, PrimitiveChoice("fling", coverage, 0.99))
    leaf = ChooseGrasps(name="choose", policy=ListPolicy(actions), k=3, validity=V,
                        fallbacks={"fling": ("pick_place",)}, line_fling=line_fling, fabric=fabric)
    leaf.tick_once()
    return bb.get(PRIMITIVE_KEY), bb.get(CANDIDATES_KEY), leaf


def test_a_centre_line_is_a_fling_without_a_width():
    assert is_centre_line_fling(LINE)
    assert not is_centre_line_fling(EDGE)
    assert not is_centre_line_fling(GraspAction("pick_drag", px(0.0, 0.0), 0.0, None))


def test_above_the_bar_a_towel_with_only_centre_lines_gets_a_pull():
    choice, cands, leaf = _choose([LINE, PULL], coverage=0.7)
    assert choice.primitive == "pick_place" and choice.fallback_from == "fling" and choice.line_fling_withheld
    assert cands == (PULL,)
    assert "1 centre-line flings withheld" in leaf.feedback_message


def test_below_the_bar_the_centre_line_fling_stays():
    choice, cands, _ = _choose([LINE, PULL], coverage=0.5)
    assert choice.primitive == "fling" and cands == (LINE,)


def test_an_edge_fling_is_kept_above_the_bar_and_the_centre_line_dropped():
    choice, cands, _ = _choose([EDGE, LINE, PULL], coverage=0.85)
    assert choice.primitive == "fling" and not choice.line_fling_withheld
    assert cands == (EDGE,)


def test_other_fabrics_and_no_config_keep_centre_lines():
    assert _choose([LINE, PULL], coverage=0.7, fabric="tshirt")[0].primitive == "fling"
    assert _choose([LINE, PULL], coverage=0.7, line_fling=None)[0].primitive == "fling"
    assert _choose([LINE, PULL], coverage=0.7, line_fling=LineFlingConfig(max_coverage=None))[0].primitive == "fling"


def test_a_fallback_for_want_of_a_valid_fling_is_not_called_withheld():
    narrow = GraspAction("fling", px(0.0, 0.0), 0.0, F * 0.08, value=5.0)  # grasps too close together
    choice, _, _ = _choose([narrow, PULL], coverage=0.7)
    assert choice.fallback_from == "fling" and not choice.line_fling_withheld


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf, True, "0.6"])
def test_config_refuses_a_bad_bar(bad):
    with pytest.raises(ConfigError):
        LineFlingConfig(max_coverage=bad)


def test_withholds_only_at_or_above_the_bar_for_the_named_fabrics():
    c = LineFlingConfig(max_coverage=0.6)
    assert c.withholds("towel", 0.6) and not c.withholds("towel", 0.59)
    assert not c.withholds("tshirt", 0.9) and not c.withholds("towel", None)
