"""Observe flags a mask the image border cuts (the cloth partly out of the camera's view) on
/observation/view_cut, and leaves a cloth inside the view unflagged."""
import py_trees
import pytest
from py_trees.common import Status

from fakes import FakeBackend, FakeCoverage, FakeDetector, FakeMasker, FakeWorld
from kinematics.errors import ConfigError
from trees.keys import OBS_VIEW_CUT_KEY
from trees.observe import Observe, ObserveConfig

BB = py_trees.blackboard.Blackboard


def observe_once(world, config=None):
    leaf = Observe("observe", "tshirt", FakeMasker(), FakeDetector(world), config=config)
    tree = py_trees.trees.BehaviourTree(leaf)
    tree.setup(timeout=5, backend=FakeBackend(world), coverage=FakeCoverage(world))
    tree.tick()
    assert leaf.status == Status.SUCCESS  # the frame is usable: the scene is what is wrong
    return leaf


def test_a_cloth_inside_the_view_is_not_flagged():
    leaf = observe_once(FakeWorld())
    assert BB.get(OBS_VIEW_CUT_KEY) is None
    assert "out of view" not in leaf.feedback_message


@pytest.mark.parametrize("offset,sides", [((0, -15), ("top",)), ((0, 12), ("bottom",)), ((-14, 0), ("left",)),
                                          ((14, 0), ("right",)), ((14, 12), ("bottom", "right"))])
def test_a_cloth_the_border_cuts_is_flagged_with_its_borders(offset, sides):
    world = FakeWorld(cloth_offset_px=list(offset))
    leaf = observe_once(world)
    cut = BB.get(OBS_VIEW_CUT_KEY)
    assert cut is not None and cut.sides == sides and all(n >= 8 for n in cut.border_px)
    assert f"cloth out of view: {cut.reason}" in leaf.feedback_message


def test_the_flag_clears_when_the_next_observation_is_in_view():
    world = FakeWorld(cloth_offset_px=[0, -15])
    leaf = Observe("observe", "tshirt", FakeMasker(), FakeDetector(world))
    tree = py_trees.trees.BehaviourTree(leaf)
    tree.setup(timeout=5, backend=FakeBackend(world), coverage=FakeCoverage(world))
    tree.tick()
    assert BB.get(OBS_VIEW_CUT_KEY) is not None
    world.cloth_offset_px = [0.0, 0.0]
    world.time_s += 0.1  # a new frame
    tree.tick()
    assert leaf.status == Status.SUCCESS and BB.get(OBS_VIEW_CUT_KEY) is None


def test_a_few_border_pixels_or_the_check_switched_off_are_not_a_cut():
    world = FakeWorld(cloth_offset_px=[0, -15])
    observe_once(world, ObserveConfig(view_cut_min_px=45))  # the box's top row has 44 pixels
    assert BB.get(OBS_VIEW_CUT_KEY) is None
    observe_once(world, ObserveConfig(view_cut_min_px=None))
    assert BB.get(OBS_VIEW_CUT_KEY) is None
    with pytest.raises(ConfigError):
        ObserveConfig(view_cut_min_px=0)
