import py_trees
import pytest
from py_trees.common import Status

from fakes import (FakeWorld, fake_leaves, fake_perception, flat_towel_uv, flat_tshirt_uv, keypoint_set, run_tree,
                   setup_kwargs)
from kinematics.errors import ConfigError
from skills.params import FoldParams, PickPlaceParams
from trees.builtin import fold_towel, fold_tshirt
from trees.config import FoldPickConfig, TreeConfig, UnfoldConfig
from trees.keys import ACTION_LOG_KEY, FAILURE_REASON_KEY, FOLDED_KEY

BB = py_trees.blackboard.Blackboard


def shirt_tree(world, fold_pick=None, **unfold_kw):
    # fold_pick off by default: the fake cloth box does not reach the sleeves' keypoints, and these
    # tests follow the planned picks
    return fold_tshirt(config=TreeConfig(unfold=UnfoldConfig(**unfold_kw), fold_pick=fold_pick),
                       leaves=fake_leaves(world), perception=fake_perception(world))


def test_tshirt_fold_order_left_sleeve_right_sleeve_shoulders():
    world = FakeWorld(coverage=0.9)
    root = shirt_tree(world)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    # Sleeves go over as one-arm folds (one pick, one place), then both arms fold the body.
    assert [(n, s) for n, s, _ in world.calls] == [
        ("fold (left sleeve)", "fold"), ("fold (right sleeve)", "fold"), ("fold (shoulders to waist)", "fold")]
    uv = flat_tshirt_uv()
    assert isinstance(world.calls[0][2], FoldParams) and world.calls[0][2].picks_px == (uv["left_sleeve"],)
    assert world.calls[1][2].picks_px == (uv["right_sleeve"],)
    assert isinstance(world.calls[2][2], FoldParams) and len(world.calls[2][2].picks_px) == 2
    assert BB.get(FOLDED_KEY) is True
    # One capture for the gate, then one before each of the three fold steps (re-detection).
    assert world.captures == 4
    assert [r.phase for r in BB.get(ACTION_LOG_KEY)] == ["fold", "fold", "fold"]


def test_unfold_runs_before_the_fold():
    world = FakeWorld(coverage=0.3)
    root = shirt_tree(world)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    skills = [s for _, s, _ in world.calls]
    assert skills[0] == "fling" and skills[-3:] == ["fold", "fold", "fold"]


def test_keypoints_are_redetected_before_each_step():
    world = FakeWorld(coverage=0.9)
    moved = dict(flat_tshirt_uv(), right_sleeve=(50.0, 30.0))

    # After the first fold step the right sleeve "moves"; the second step must use its new place.
    root = shirt_tree(world)
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(timeout=5, **setup_kwargs(world))
    for _ in range(500):
        tree.tick()
        if len(world.calls) == 1:
            world.uv = moved
        if root.status != Status.RUNNING:
            break
    assert world.calls[1][2].picks_px == ((50.0, 30.0),)


def test_failed_fold_step_is_retried_then_succeeds():
    world = FakeWorld(coverage=0.9)
    world.script("fold", "no cloth grasped: left", True)
    root = shirt_tree(world)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    assert [n for n, _, _ in world.calls][:2] == ["fold (left sleeve)", "fold (left sleeve)"]
    # The first try leaves the arm to the skill; the retry forces one arm.
    assert world.calls[0][2].arm is None and world.calls[1][2].arm == "left"


def test_sleeve_retries_try_each_arm():
    world = FakeWorld(coverage=0.9)
    world.script("fold", "unreachable: a", "unreachable: b", True)
    root = shirt_tree(world)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    assert [p.arm for _, _, p in world.calls[:3]] == [None, "left", "right"]


def test_pick_and_place_sleeves_remain_available():
    from trees.fold_plans import tshirt_steps
    from trees.config import TshirtFoldConfig
    steps = tshirt_steps(TshirtFoldConfig(sleeve_skill="pick_place"))
    assert [s.skill for s in steps] == ["pick_place", "pick_place", "fold"]
    assert isinstance(steps[0].plan(keypoint_set("tshirt", flat_tshirt_uv()), None), PickPlaceParams)
    with pytest.raises(ConfigError, match="sleeve_skill"):
        TshirtFoldConfig(sleeve_skill="fling")


def test_two_arm_fold_retries_leave_the_arms_to_the_skill():
    world = FakeWorld(coverage=0.9)
    world.script("fold", True, True, "unreachable: a", True)
    root = shirt_tree(world)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    assert [p.arm for _, _, p in world.calls[2:4]] == [None, None]


def test_three_failures_of_a_fold_step_end_with_reason():
    world = FakeWorld(coverage=0.9)
    world.script("fold", "unreachable: a", "unreachable: b", "unreachable: c")
    root = shirt_tree(world)
    run_tree(root, world)
    assert root.status == Status.FAILURE
    assert len(world.calls) == 3
    assert BB.get(FAILURE_REASON_KEY) == "unreachable: c"
    assert BB.get(FOLDED_KEY) is False


def test_missing_fold_keypoint_fails_with_its_name():
    world = FakeWorld(coverage=0.9)
    root = shirt_tree(world, required_keypoints=("left_shoulder",))
    uv = flat_tshirt_uv()
    del uv["left_sleeve"]
    world.uv = uv
    run_tree(root, world)
    assert root.status == Status.FAILURE
    assert world.calls == []
    assert "left_sleeve" in BB.get(FAILURE_REASON_KEY)


def test_action_budget_covers_unfold_and_fold():
    world = FakeWorld(coverage=0.9)
    root = shirt_tree(world, max_actions=2)
    run_tree(root, world)
    assert root.status == Status.FAILURE
    assert len(world.calls) == 2
    assert "action budget spent" in BB.get(FAILURE_REASON_KEY)


def test_towel_folds_in_half_twice():
    world = FakeWorld(fabric="towel", coverage=0.9, uv=flat_towel_uv())
    root = fold_towel(leaves=fake_leaves(world), perception=fake_perception(world))
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    assert [n for n, _, _ in world.calls] == ["fold (in half)", "fold (in half again)"]
    assert all(isinstance(p, FoldParams) for _, _, p in world.calls)


def test_fold_trees_refuse_the_other_fabric():
    world = FakeWorld()
    with pytest.raises(ConfigError, match="folds a tshirt"):
        fold_tshirt(fabric="towel", leaves=fake_leaves(world), perception=fake_perception(world))
    with pytest.raises(ConfigError, match="unknown fabric"):
        fold_towel(fabric="sock", leaves=fake_leaves(world), perception=fake_perception(world))


def test_fold_picks_move_onto_the_cloth_and_deeper_on_each_retry():
    # The fake cloth is the box u 10..53, v 10..39; the left sleeve's keypoint (8, 22) lies off it.
    world = FakeWorld(coverage=0.9)
    world.script("fold", "no cloth grasped: left", "no cloth grasped: left", True)
    root = shirt_tree(world, fold_pick=FoldPickConfig(insets_px=(2.0, 6.0, 10.0)))
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    picks = [p.picks_px[0] for _, _, p in world.calls[:3]]
    places = [p.places_px[0] for _, _, p in world.calls[:3]]
    assert [u for u, _ in picks] == [11.0, 15.0, 19.0]  # 2, 6 and 10 px inside the box's left edge
    assert all(v == 22.0 for _, v in picks)
    # The place moves with the pick, so the carried layer lands as planned.
    assert places[1][0] - places[0][0] == pytest.approx(4.0) and places[2][0] - places[0][0] == pytest.approx(8.0)
