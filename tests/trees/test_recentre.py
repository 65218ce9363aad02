"""trees.recentre in the unfold tree, on the scripted fakes: a cloth the image border cuts is carried
back into view before the unfold goes on, and when it cannot be, the tree fails naming the fault."""
import py_trees
from py_trees.common import Status

from fakes import FakeBackend, FakeWorld, fake_leaves, fake_perception, run_tree, setup_kwargs
from perception.grasping.recentre import RecentreConfig
from skills.params import PickPlaceParams
from trees.builtin import unfold
from trees.config import TreeConfig, UnfoldConfig
from trees.keys import ACTION_LOG_KEY, FAILURE_REASON_KEY, OBS_VIEW_CUT_KEY
from trees.recentre import PlanRecentre
from trees.validity import ValidityVerdict

BB = py_trees.blackboard.Blackboard


def build(world, **unfold_kw):
    return unfold(fabric=world.fabric, config=TreeConfig(unfold=UnfoldConfig(**unfold_kw)),
                  leaves=fake_leaves(world), perception=fake_perception(world))


def recentres(world):
    return [params for name, _, params in world.calls if name.startswith("recentre pick_place")]


def in_view(world):
    return all(abs(x) < 8 for x in world.cloth_offset_px)  # the box is 10 px from each border


def test_a_cloth_cut_at_the_start_is_carried_back_and_the_unfold_goes_on():
    world = FakeWorld(coverage=0.3, cloth_offset_px=[0.0, -15.0])  # 5 of its 30 rows above the top border
    root = build(world)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    carries = recentres(world)
    assert carries and isinstance(carries[0], PickPlaceParams)
    assert carries[0].place_px[1] > carries[0].pick_px[1]  # down, away from the top border
    assert in_view(world) and BB.get(OBS_VIEW_CUT_KEY) is None
    log = BB.get(ACTION_LOG_KEY)
    assert log[0].phase == "recentre" and log[0].success and log[0].executed
    assert any(r.phase == "unfold" for r in log[1:])  # and then it unfolded


def test_the_gate_stays_shut_while_the_cloth_is_cut():
    # Coverage and keypoints already pass the gate; the cut cloth must come back into view first.
    world = FakeWorld(coverage=0.95, cloth_offset_px=[14.0, 0.0])
    root = build(world)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    assert len(recentres(world)) >= 1 and in_view(world)
    assert [s for _, s, _ in world.calls] == ["pick_place"] * len(recentres(world))  # nothing but the carry


def test_a_cloth_cut_after_an_action_is_carried_back():
    world = FakeWorld(coverage=0.3)
    world.script("fling", True)
    root = build(world)
    tree = py_trees.trees.BehaviourTree(root)
    backend = FakeBackend(world)
    tree.setup(timeout=5, **setup_kwargs(world, backend))
    for _ in range(2000):
        if world.calls and world.calls[-1][1] == "fling" and not world.cloth_offset_px[1]:
            backend.displace_cloth(0.0, -0.3)  # the fling threw it toward the front (15 px down)
        tree.tick()
        if root.status in (Status.SUCCESS, Status.FAILURE):
            break
    assert root.status == Status.SUCCESS
    names = [n for n, _, _ in world.calls]
    first = names.index(next(n for n in names if n.startswith("recentre pick_place")))
    assert names[first] == "recentre pick_place (after action)" and first >= 1
    assert in_view(world)


def test_nothing_within_reach_fails_naming_the_fault(monkeypatch):
    class NoReach:
        def check(self, frame, mask, action):
            return ValidityVerdict(False, "pick_place: pick is 0.900 m from the left base (reach 0.23-0.69 m)")

    monkeypatch.setattr(PlanRecentre, "setup", lambda self, **kw: setattr(self, "validity", NoReach()))
    world = FakeWorld(coverage=0.3, cloth_offset_px=[0.0, 15.0])
    root = build(world)
    run_tree(root, world)
    assert root.status == Status.FAILURE and world.calls == []
    reason = BB.get(FAILURE_REASON_KEY)
    assert reason.startswith("cloth out of view: cut by the bottom image border (44 mask px on it); "
                             "no recentre pick & place the arms can execute (6 proposed, 0 refused")
    assert "0.900 m from the left base" in reason


def test_a_carry_that_keeps_failing_ends_after_max_recentres():
    world = FakeWorld(coverage=0.3, cloth_offset_px=[0.0, -15.0])
    world.script("pick_place", *["lost the cloth: the left gripper is empty after the lift"] * 5)
    root = build(world, max_failures_in_row=10, recentre=RecentreConfig(max_recentres=2))
    run_tree(root, world)
    assert root.status == Status.FAILURE
    assert len(recentres(world)) == 2
    assert BB.get(FAILURE_REASON_KEY) == ("cloth out of view: still cut by the top image border (44 mask px on it) "
                                          "after 2 recentres (RecentreConfig.max_recentres 2)")


def test_a_sliver_in_view_has_nothing_to_grasp():
    world = FakeWorld(coverage=0.3, cloth_offset_px=[0.0, -38.0])  # two rows in view
    root = build(world)
    run_tree(root, world)
    assert root.status == Status.FAILURE and world.calls == []
    assert BB.get(FAILURE_REASON_KEY).startswith("cloth out of view: cut by the top image border (44 mask px on it); "
                                                 "no recentre: no graspable cloth in view")


def test_with_the_recentre_off_the_cut_is_recorded_and_nothing_carries():
    world = FakeWorld(coverage=0.3, cloth_offset_px=[0.0, -15.0])
    root = build(world, recentre=None)
    run_tree(root, world)
    assert root.status == Status.SUCCESS  # the old behaviour: the gate does not look at the cut
    assert recentres(world) == [] and BB.get(OBS_VIEW_CUT_KEY) is not None
