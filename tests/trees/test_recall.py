import numpy as np
import py_trees
from py_trees.common import Status

from fakes import FakeWorld, fake_leaves, fake_perception, flat_tshirt_uv, keypoint_set, setup_kwargs
from trees.builtin import fold_tshirt
from trees.config import KeypointRecallConfig, TreeConfig
from trees.keys import FAILURE_REASON_KEY
from trees.recall import RECALLED_KEY, recall

BB = py_trees.blackboard.Blackboard


def test_recall_fills_only_undetected_keypoints_away_from_picks_and_on_cloth():
    uv = flat_tshirt_uv()
    before = keypoint_set("tshirt", uv)
    now = keypoint_set("tshirt", {"right_sleeve": (57.0, 23.0)})  # only one found now
    mask = np.ones((64, 64), bool)
    mask[30:50, 14:34] = False  # the cloth has left the left waist corner's neighbourhood
    cfg = KeypointRecallConfig(moved_radius_px=10, snap_radius_px=6)
    merged, names = recall(now, before, mask, [uv["left_sleeve"]], cfg)
    assert merged.uv("right_sleeve").tolist() == [57.0, 23.0]  # a fresh detection wins
    assert merged.get("left_sleeve") is None  # picked by the last fold: it moved
    assert merged.get("left_waist") is None  # no cloth under it any more
    assert set(names) == {"left_shoulder", "right_shoulder", "right_waist"}
    # a larger snap radius finds where the dragged corner went: the cloth's nearest pixel
    snapped, names = recall(now, before, mask, [uv["left_sleeve"]], KeypointRecallConfig(moved_radius_px=10, snap_radius_px=12))
    assert "left_waist" in names and snapped.uv("left_waist").tolist() == [34.0, 40.0]
    off, none = recall(now, before, mask, [], KeypointRecallConfig(enabled=False))
    assert off is now and none == ()


def test_a_detection_far_from_an_untouched_keypoint_is_distrusted():
    # Flat T-shirt seed 2 after both sleeves: the detector put "right_shoulder" on the hem corner.
    uv = flat_tshirt_uv()
    before = keypoint_set("tshirt", uv)
    mask = np.ones((64, 64), bool)
    cfg = KeypointRecallConfig(moved_radius_px=5, snap_radius_px=8)
    jumped = dict(uv, right_shoulder=uv["right_waist"], left_shoulder=(uv["left_shoulder"][0] + 3.0, uv["left_shoulder"][1]))
    merged, names = recall(keypoint_set("tshirt", jumped), before, mask, [uv["left_sleeve"]], cfg)
    assert merged.uv("right_shoulder").tolist() == list(uv["right_shoulder"])  # kept where it was
    assert "right_shoulder (kept)" in names
    assert merged.uv("left_shoulder").tolist() == [uv["left_shoulder"][0] + 3.0, uv["left_shoulder"][1]]  # dragged a bit: fresh wins
    # A pick near it since: the fold may have carried it anywhere, so the fresh detection stands.
    merged, names = recall(keypoint_set("tshirt", jumped), before, mask, [uv["right_shoulder"]], cfg)
    assert merged.uv("right_shoulder").tolist() == list(uv["right_waist"]) and not any("right_shoulder" in n for n in names)


def _run(world, config, lose_after_first=True):
    root = fold_tshirt(config=config, leaves=fake_leaves(world), perception=fake_perception(world))
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(timeout=5, **setup_kwargs(world))
    for _ in range(500):
        tree.tick()
        if lose_after_first and len(world.calls) == 1:
            world.uv = {}  # the detector finds nothing on the partly folded shirt
        if root.status != Status.RUNNING:
            break
    return root


def test_fold_sequence_goes_on_with_keypoints_the_last_folds_left_alone():
    world = FakeWorld(coverage=0.9)
    uv = flat_tshirt_uv()
    # fold_pick off: the fake cloth box does not reach the sleeves' keypoints, and this test follows them
    root = _run(world, TreeConfig(recall=KeypointRecallConfig(moved_radius_px=10), fold_pick=None))
    assert root.status == Status.SUCCESS, BB.get(FAILURE_REASON_KEY)
    assert [s for _, s, _ in world.calls] == ["fold", "fold", "fold"]  # sleeves are one-arm folds
    assert world.calls[1][2].picks_px == (uv["right_sleeve"],)
    assert "right_sleeve" not in BB.get(RECALLED_KEY)  # picked by the second fold: not recalled for the third
    assert "left_shoulder" in BB.get(RECALLED_KEY)


def test_without_recall_the_second_sleeve_fails_for_missing_keypoints():
    world = FakeWorld(coverage=0.9)
    root = _run(world, TreeConfig(recall=KeypointRecallConfig(enabled=False)))
    assert root.status == Status.FAILURE
    assert "needs keypoints" in BB.get(FAILURE_REASON_KEY)


def test_a_towel_missing_one_corner_gets_the_parallelogram_one_on_the_cloth():
    from trees.recall import complete_towel_corner
    uv = {"corner1": (12.0, 14.0), "corner2": (52.0, 14.0), "corner3": (52.0, 34.0)}
    mask = np.zeros((64, 64), bool)
    mask[14:34, 12:50] = True  # the cloth ends a pixel short of the parallelogram corner (12, 34)
    done, names = complete_towel_corner(keypoint_set("towel", uv), mask, KeypointRecallConfig())
    assert names == ("corner4 (completed)",)
    assert np.linalg.norm(done.uv("corner4") - [12.0, 34.0]) <= 1.5
    empty = np.zeros((64, 64), bool)
    same, none = complete_towel_corner(keypoint_set("towel", uv), empty, KeypointRecallConfig())
    assert none == () and same.get("corner4") is None
