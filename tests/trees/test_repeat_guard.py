from py_trees.common import Status

from fakes import FakeWorld, fake_leaves, fake_perception, run_tree
from perception.grasping.base import GraspAction
from skills.params import LineGraspParams, PickPlaceParams
from trees.builtin import unfold
from trees.config import RepeatGuardConfig, TreeConfig, UnfoldConfig
from trees.episode import ActionRecord
from trees.grasps import _same_grasp, unproductive_params


def _rec(i, primitive, params, cov, phase="unfold", executed=True):
    return ActionRecord(i, executed, phase, primitive, params, "", cov, i, True, "", 1.0, float(i))


def test_only_recent_actions_that_did_not_raise_coverage_count():
    cfg = RepeatGuardConfig(lookback=3, min_gain=0.02)
    a, b, c = (LineGraspParams((100.0 * k, 50.0), 0.0) for k in (1, 2, 3))
    log = [_rec(1, "fling", a, 0.30), _rec(2, "fling", b, 0.31), _rec(3, "fling", c, 0.50),
           _rec(4, "pick_place", PickPlaceParams((1.0, 1.0), (2.0, 2.0)), 0.50)]
    # a (+0.01) fell out of the lookback, b gained 0.19, c gained nothing
    assert unproductive_params(log, 0.51, "fling", cfg) == [c]
    assert unproductive_params(log, 0.51, "pick_place", cfg)[0].pick_px == (1.0, 1.0)


def test_same_grasp_compares_line_angles_modulo_pi():
    cfg = RepeatGuardConfig()
    assert _same_grasp(LineGraspParams((320.0, 350.0), 3.12), LineGraspParams((321.0, 355.0), 0.01), cfg)
    assert not _same_grasp(LineGraspParams((320.0, 350.0), 1.57), LineGraspParams((320.0, 350.0), 0.0), cfg)
    assert not _same_grasp(LineGraspParams((320.0, 350.0), 0.0), LineGraspParams((400.0, 350.0), 0.0), cfg)


def test_two_arm_pulls_the_same_way_are_the_same_pull_wherever_the_cloth_lies():
    cfg = RepeatGuardConfig()

    def pull(y, dy, x=(200.0, 440.0)):
        return PickPlaceParams((x[0], y), (x[0], y + dy), pick2_px=(x[1], y), place2_px=(x[1], y + dy))
    # the bottom edge pulled down, then pulled down again 40 px further out: the same pull
    assert _same_grasp(pull(350.0, 30.0), pull(390.0, 30.0), cfg)
    assert not _same_grasp(pull(350.0, 30.0), pull(150.0, -30.0), cfg)  # the opposite edge
    # one-arm pulls still compare their picks
    assert not _same_grasp(PickPlaceParams((200.0, 350.0), (200.0, 380.0)),
                           PickPlaceParams((200.0, 390.0), (200.0, 420.0)), cfg)


class SpreadPolicy:
    """Best-first candidates 100 px apart, always in the same order."""

    name = "spread"

    def candidates(self, frame, mask, primitive, keypoints=None, k=5):
        return [GraspAction(primitive, (10.0 + 100 * i, 20.0), 0.0, 20.0, 0.0, value=1.0 - 0.1 * i)
                for i in range(k)]


def _flings(guard):
    world = FakeWorld(coverage=0.3, gain={})  # nothing the robot does raises coverage
    root = unfold(fabric=world.fabric, config=TreeConfig(unfold=UnfoldConfig(max_actions=4, repeat_guard=guard,
                                                                              validity=None)),
                  leaves=fake_leaves(world), perception=fake_perception(world, SpreadPolicy()))
    run_tree(root, world, max_ticks=5000)
    assert root.status == Status.FAILURE
    return [params.center_px for _, skill, params in world.calls if skill == "fling"]


def test_a_fling_that_did_not_help_is_not_simply_repeated():
    centres = _flings(RepeatGuardConfig())
    assert len(centres) == 4 and len(set(centres)) >= 3
    assert len(set(_flings(RepeatGuardConfig(enabled=False)))) == 1
