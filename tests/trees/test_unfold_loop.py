import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from fakes import (FakeBackend, FakeCoverage, FakeGraspPolicy, FakeWorld, fake_leaves, fake_perception, flat_tshirt_uv,
                   flat_towel_uv, keypoint_set, run_tree)
from kinematics.errors import ConfigError
from trees.gate import PAPER_GATE, FlatGateConfig, cloth_reaches_missing_corner
from trees.grasps import CandidateParamsConfig
from trees.config import PrimitivePolicyConfig, StallEscapeConfig, TreeConfig, UnfoldConfig, tshirt_same_side_pairs
from trees.builtin import fold_towel, fold_tshirt, unfold
from trees.keys import ACTION_LOG_KEY, ACTIONS_KEY, FAILURE_REASON_KEY, PRIMITIVE_KEY

BB = py_trees.blackboard.Blackboard


def build(world, policy=None, seed=0, **unfold_kw):
    cfg = TreeConfig(seed=seed, unfold=UnfoldConfig(**unfold_kw))
    return unfold(fabric=world.fabric, config=cfg, leaves=fake_leaves(world),
                  perception=fake_perception(world, policy))


def skills_called(world):
    return [skill for _, skill, _ in world.calls]


def test_gate_passes_without_acting_when_already_unfolded():
    world = FakeWorld(coverage=0.85)
    root = build(world)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    assert world.calls == []
    assert BB.get(ACTIONS_KEY) == 0


def test_gate_is_strictly_above_s2():
    world = FakeWorld(coverage=0.8, gain={"pick_place": 0.0, "pick_drag": 0.0, "fling": 0.0})
    root = build(world, max_actions=2)
    run_tree(root, world)
    assert root.status == Status.FAILURE
    assert len(world.calls) == 2


def test_gate_needs_the_keypoints():
    uv = flat_tshirt_uv()
    del uv["right_sleeve"]
    world = FakeWorld(coverage=0.95, uv=uv, gain={})
    root = build(world, max_actions=3)
    run_tree(root, world)
    assert root.status == Status.FAILURE  # never detects the sleeve, so never "unfolded"
    assert len(world.calls) == 3
    # Keypoints of the gate can be narrowed by config:
    world2 = FakeWorld(coverage=0.95, uv=uv)
    root2 = build(world2, required_keypoints=("left_shoulder", "right_shoulder"))
    run_tree(root2, world2)
    assert root2.status == Status.SUCCESS and world2.calls == []


def test_low_coverage_flings_until_the_gate_passes():
    world = FakeWorld(coverage=0.3)
    root = build(world, seed=0)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    # 0.3 -> 0.55 -> 0.8 (not > S2) -> ... P(fling) is 0.99 below S1 and 0.01 at 0.8.
    assert skills_called(world)[:2] == ["fling", "fling"]
    assert world.coverage > 0.8
    log = BB.get(ACTION_LOG_KEY)
    assert [r.primitive for r in log] == skills_called(world)
    assert log[0].coverage_before == pytest.approx(0.3)
    assert log[1].coverage_before == pytest.approx(0.55)


def test_budget_of_actions_ends_with_failure_and_reason():
    world = FakeWorld(coverage=0.3, gain={})
    root = build(world, max_actions=20)
    run_tree(root, world, max_ticks=5000)
    assert root.status == Status.FAILURE
    assert len(world.calls) == 20
    assert "action budget spent: 20 of 20" in BB.get(FAILURE_REASON_KEY)


def test_refused_attempt_falls_back_to_next_best_candidate():
    world = FakeWorld(coverage=0.3)
    world.script("fling", "refused: unreachable left arm", "refused: clearance")
    policy = FakeGraspPolicy()
    root = build(world, policy)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    centres = [params.center_px[0] for _, _, params in world.calls[:3]]
    assert centres == [10.0, 11.0, 12.0]  # candidates 1, 2, 3 of the same choice
    assert policy.asked[0] == "fling" and len(policy.asked) == len(world.calls) - 2
    log = BB.get(ACTION_LOG_KEY)
    assert [r.success for r in log[:3]] == [False, False, True]
    assert log[0].reason == "refused: unreachable left arm"


def test_executed_failure_chooses_again_on_the_new_observation():
    # The robot moved the cloth: the old candidates are stale, so the loop asks the policy again.
    world = FakeWorld(coverage=0.3)
    world.script("fling", "no cloth grasped: left", "no cloth grasped: right")
    policy = FakeGraspPolicy()
    root = build(world, policy)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    assert len(policy.asked) == len(world.calls)
    assert [params.center_px[0] for _, _, params in world.calls[:3]] == [10.0, 10.0, 10.0]


def test_refused_plans_are_logged_but_not_counted_as_actions():
    world = FakeWorld(coverage=0.3)
    world.script("fling", "refused: clearance", "refused: unreachable")
    root = build(world)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    log = BB.get(ACTION_LOG_KEY)
    assert [r.executed for r in log[:3]] == [False, False, True]
    assert [r.index for r in log] == list(range(1, len(log) + 1))
    assert BB.get(ACTIONS_KEY) == len(log) - 2


def test_a_refusal_with_candidates_left_is_not_a_failure_in_a_row():
    world = FakeWorld(coverage=0.3)
    world.script("fling", "no cloth grasped: x", "refused: y", "no cloth grasped: z", True)
    root = build(world)
    run_tree(root, world)
    # Executed failure (1, choose again), refusal with candidates left (still 1, next-best),
    # executed failure (2, choose again), success.
    assert root.status == Status.SUCCESS
    log = BB.get(ACTION_LOG_KEY)
    assert [r.success for r in log[:4]] == [False, False, False, True]
    assert [r.params.center_px[0] for r in log[:4]] == [10.0, 10.0, 11.0, 10.0]


def test_refused_candidates_are_not_proposed_again_until_the_cloth_moves():
    world = FakeWorld(coverage=0.3)
    world.script("fling", *["refused: clearance"] * 5)
    root = build(world, primitive_fallbacks={})  # the refusal memory alone
    run_tree(root, world)
    # All five refused (1 failure); the next two draws find nothing new (2, 3): episode over.
    assert root.status == Status.FAILURE
    assert len(world.calls) == 5
    assert "all refused earlier in this scene" in BB.get(FAILURE_REASON_KEY)


def test_refused_memory_is_cleared_by_an_executed_action():
    world = FakeWorld(coverage=0.3)
    world.script("fling", "refused: a", True, "refused: b")
    root = build(world)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    centres = [p.center_px[0] for _, _, p in world.calls[:4]]
    # After the executed fling the first candidate (refused before) is proposed again.
    assert centres == [10.0, 11.0, 10.0, 11.0]


def test_a_choice_with_its_only_candidate_refused_is_a_failure():
    world = FakeWorld(coverage=0.3)
    world.script("fling", "refused: a")
    root = build(world, FakeGraspPolicy(n=1), primitive_fallbacks={})
    run_tree(root, world)
    # Refused (1); the scene is unchanged, so the next draws find nothing new (2, 3).
    assert root.status == Status.FAILURE
    assert BB.get(ACTIONS_KEY) == 0
    assert len(world.calls) == 1
    assert BB.get(FAILURE_REASON_KEY).startswith("3 failed attempts in a row")


def test_three_failures_in_a_row_end_the_episode():
    world = FakeWorld(coverage=0.3)
    world.script("fling", "unreachable: a", "unreachable: b", "no cloth grasped: c")
    root = build(world)
    run_tree(root, world)
    assert root.status == Status.FAILURE
    assert len(world.calls) == 3
    reason = BB.get(FAILURE_REASON_KEY)
    assert reason.startswith("3 failed attempts in a row") and "no cloth grasped: c" in reason


def test_a_backend_failure_ends_the_episode_at_once():
    world = FakeWorld(coverage=0.3)
    world.script("fling", "backend: ClothUnstable: nodes below the table", True, True)
    root = build(world)
    run_tree(root, world)
    assert root.status == Status.FAILURE
    assert len(world.calls) == 1
    assert BB.get(FAILURE_REASON_KEY).startswith("the backend failed; the episode stops (last: backend: ClothUnstable")


def test_a_success_resets_the_failure_count():
    world = FakeWorld(coverage=0.3)
    world.script("fling", "unreachable: a", "unreachable: b", True, "unreachable: c", "unreachable: d")
    root = build(world)
    run_tree(root, world)
    assert root.status == Status.SUCCESS


def test_no_candidates_counts_as_failure_not_action():
    world = FakeWorld(coverage=0.3)
    root = build(world, FakeGraspPolicy(empty_for=("fling", "pick_place")))
    run_tree(root, world)
    assert root.status == Status.FAILURE
    assert world.calls == []
    assert BB.get(ACTIONS_KEY) == 0
    assert "no valid fling grasp candidate" in BB.get(FAILURE_REASON_KEY)


def test_a_fling_without_valid_grasps_falls_back_to_pick_place():
    world = FakeWorld(coverage=0.3)
    root = build(world, FakeGraspPolicy(empty_for=("fling",)))
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    assert skills_called(world)[0] == "pick_place"
    assert BB.get(ACTION_LOG_KEY)[0].primitive == "pick_place"


def test_single_primitive_baselines_do_not_fall_back():
    world = FakeWorld(coverage=0.3)
    cfg = TreeConfig(seed=0, unfold=UnfoldConfig(policy=PrimitivePolicyConfig(mode="fling")))
    root = unfold(fabric=world.fabric, config=cfg, leaves=fake_leaves(world),
                  perception=fake_perception(world, FakeGraspPolicy(empty_for=("fling",))))
    run_tree(root, world)
    assert root.status == Status.FAILURE and world.calls == []


def _build_mode(world, mode, pairs):
    cfg = TreeConfig(seed=0, unfold=UnfoldConfig(policy=PrimitivePolicyConfig(mode=mode), max_actions=1,
                                                 same_side_pairs=pairs))
    return unfold(fabric=world.fabric, config=cfg, leaves=fake_leaves(world),
                  perception=fake_perception(world, FakeGraspPolicy(empty_for=("pick_drag",))))


def test_quasi_static_baseline_falls_back_from_drag_to_place_only():
    # "pp+pd" may swap an impossible pick & drag (two grasps too close on a small pile) for a pick
    # & place, both in its set; it must not take the multi policy's fling route.
    world = FakeWorld(coverage=0.81, uv=dict(flat_tshirt_uv()))
    del world.uv["right_waist"]
    pairs = {"tshirt": tshirt_same_side_pairs(0.40), "towel": ()}
    root = _build_mode(world, "pp+pd", pairs)
    run_tree(root, world)
    assert skills_called(world) == ["pick_place"]
    assert BB.get(PRIMITIVE_KEY).fallback_from == "pick_drag"
    world2 = FakeWorld(coverage=0.81, uv=dict(flat_tshirt_uv()))
    del world2.uv["right_waist"]
    root2 = _build_mode(world2, "pd", pairs)
    run_tree(root2, world2)
    assert root2.status == Status.FAILURE and world2.calls == []


def test_fallbacks_stay_inside_the_policys_primitives():
    cfg = UnfoldConfig()
    assert cfg.fallbacks_for("multi") == {"fling": ("pick_place",), "pick_drag": ("pick_place",)}
    assert cfg.fallbacks_for("pp+pd") == {"pick_drag": ("pick_place",)}
    assert cfg.fallbacks_for("fling") == cfg.fallbacks_for("pp") == cfg.fallbacks_for("pd") == {}
    with pytest.raises(ConfigError, match="unknown policy 'sweep'"):
        cfg.fallbacks_for("sweep")


def _first_quasi_static_seed(coverage):
    # The tree draws from default_rng(seed); find a seed whose first draw is quasi-static.
    for seed in range(100):
        if np.random.default_rng(seed).random() >= 0.01:
            return seed


def test_eq4_branch_in_the_tree_drag_when_sleeve_shortened():
    # The fake shirt's shoulder->sleeve distance is 0.344 m; d0 = 0.40 m makes it "shortened".
    world = FakeWorld(coverage=0.81, uv=dict(flat_tshirt_uv()))
    del world.uv["right_waist"]  # keeps the gate closed so that the loop acts once
    seed = _first_quasi_static_seed(0.81)
    pairs = {"tshirt": tshirt_same_side_pairs(0.40), "towel": ()}
    root = build(world, seed=seed, max_actions=1, same_side_pairs=pairs)
    run_tree(root, world)
    assert skills_called(world) == ["pick_drag"]
    assert BB.get(PRIMITIVE_KEY).drag_side in ("left", "right")


def test_eq4_branch_in_the_tree_place_when_sleeve_at_flat_length():
    world = FakeWorld(coverage=0.81, uv=dict(flat_tshirt_uv()))
    del world.uv["right_waist"]
    seed = _first_quasi_static_seed(0.81)
    pairs = {"tshirt": tshirt_same_side_pairs(0.30), "towel": ()}
    root = build(world, seed=seed, max_actions=1, same_side_pairs=pairs)
    run_tree(root, world)
    assert skills_called(world) == ["pick_place"]
    params = world.calls[0][2]
    assert params.place_px == pytest.approx((30.0, 20.0))  # centre + width * (cos 0, sin 0)


def test_interrupt_terminates_the_running_skill():
    world = FakeWorld(coverage=0.3, ticks_per_skill=50)
    backend = FakeBackend(world)
    root = build(world)
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(timeout=5, backend=backend, coverage=FakeCoverage(world))
    for _ in range(10):
        tree.tick()
    assert root.status == Status.RUNNING and world.calls
    root.stop(Status.INVALID)  # what the executive does on Ctrl-C
    assert world.terminated == ["fling"]
    assert backend.stopped == 1 and sorted(backend.opened) == ["left", "right"]


@pytest.mark.parametrize("factory,fabric", [(fold_tshirt, "tshirt"), (fold_towel, "towel"), (unfold, "tshirt"),
                                            (unfold, "towel")])
def test_every_node_has_a_unique_explicit_name(factory, fabric):
    world = FakeWorld(fabric=fabric)
    root = factory(fabric=fabric, leaves=fake_leaves(world), perception=fake_perception(world))
    names = [b.name for b in root.iterate()]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
    assert not [n for n in names if ":" in n]  # Graphviz would read "a:b" as node a, port b
    assert not any("-" in n and len(n) > 30 and n.count("-") >= 4 for n in names)  # no UUID names


# ---- the towel's flat gate and the unfold pick & place lift ----

def _towel(coverage, **kw):
    return FakeWorld(fabric="towel", coverage=coverage, uv=flat_towel_uv(), **kw)


def test_towel_gate_needs_the_flat_bar_by_default():
    # 0.86 is above S2 with every corner detected: the paper's gate passes, ours acts on.
    world = _towel(0.86, gain={"fling": 0.0, "pick_place": 0.025, "pick_drag": 0.0})
    root = build(world, seed=0)
    run_tree(root, world)
    assert root.status == Status.SUCCESS
    assert len(world.calls) == 2  # 0.86 -> 0.885 -> 0.91 >= 0.9
    assert world.coverage == pytest.approx(0.91)


def test_paper_gate_is_available_by_config():
    world = _towel(0.82)
    root = build(world, flat_gate=PAPER_GATE)
    run_tree(root, world)
    assert root.status == Status.SUCCESS and world.calls == []


def test_flat_bar_is_per_fabric():
    world = FakeWorld(coverage=0.82)  # the T-shirt keeps the paper's gate
    run_tree(build(world), world)
    assert world.calls == []
    world2 = FakeWorld(coverage=0.82)
    run_tree(build(world2, flat_gate=FlatGateConfig({"tshirt": 0.9}), max_actions=1), world2)
    assert len(world2.calls) == 1


def test_flat_gate_config_rejects_bad_values():
    with pytest.raises(ConfigError, match="unknown fabrics"):
        FlatGateConfig({"sock": 0.9})
    with pytest.raises(ConfigError, match=r"\[0, 1\]"):
        FlatGateConfig({"towel": 1.5})
    with pytest.raises(ConfigError, match="corner_max_inside_px"):
        FlatGateConfig(corner_max_inside_px=-1.0)
    with pytest.raises(ConfigError, match="pick_place_lift_m"):
        CandidateParamsConfig(pick_place_lift_m=0.0)


def test_unfold_pick_place_is_carried_low():
    world = _towel(0.7, gain={"fling": 0.0, "pick_place": 0.2, "pick_drag": 0.0})
    root = build(world, FakeGraspPolicy(), seed=1, primitive_fallbacks={})
    run_tree(root, world)
    pp = [p for _, skill, p in world.calls if skill == "pick_place"]
    assert pp and all(p.lift_m == pytest.approx(0.05) for p in pp)
    world2 = _towel(0.7, gain={"fling": 0.0, "pick_place": 0.2, "pick_drag": 0.0})
    run_tree(build(world2, seed=1, candidate_params=CandidateParamsConfig(None)), world2)
    assert all(p.lift_m is None for _, skill, p in world2.calls if skill == "pick_place")


def test_a_refused_low_pick_place_is_not_proposed_again():
    # The refusal memory compares grasps whatever their lift.
    world = _towel(0.82)
    world.script("pick_place", *["refused: clearance"] * 5)
    root = build(world, primitive_fallbacks={})
    run_tree(root, world)
    assert root.status == Status.FAILURE
    picks = [p.pick_px for _, skill, p in world.calls if skill == "pick_place"]
    assert len(picks) == len(set(picks)) == 5


def _three_corners():
    uv = flat_towel_uv()
    del uv["corner3"]
    return uv


def test_towel_gate_takes_a_missed_corner_the_cloth_reaches():
    world = FakeWorld(fabric="towel", coverage=0.92, uv=_three_corners())
    run_tree(build(world), world)
    assert world.calls == []
    # Below the flat bar, or with the inference off, the corner must be detected.
    world2 = FakeWorld(fabric="towel", coverage=0.84, uv=_three_corners(), gain={})
    run_tree(build(world2, max_actions=2), world2)
    assert len(world2.calls) == 2
    world3 = FakeWorld(fabric="towel", coverage=0.9, uv=_three_corners(), gain={})
    run_tree(build(world3, max_actions=2, flat_gate=FlatGateConfig(infer_towel_corner=False)), world3)
    assert len(world3.calls) == 2


def test_a_corner_turned_under_is_not_inferred():
    kps = keypoint_set("towel", {"corner1": (100.0, 100.0), "corner2": (300.0, 100.0), "corner4": (100.0, 250.0)})
    mask = np.zeros((480, 640), bool)
    mask[100:251, 100:301] = True
    assert cloth_reaches_missing_corner(kps, mask, 10.0) == "corner3"
    u, v = np.meshgrid(np.arange(640), np.arange(480))
    under = mask & ~((u - 300) + (v - 250) > -60)  # a 60 px triangle folded away at corner3
    assert cloth_reaches_missing_corner(kps, under, 10.0) is None
    assert cloth_reaches_missing_corner(kps, mask & ~((u - 300) + (v - 250) > -8), 10.0) == "corner3"


def _towel_two_corners_hidden(coverage, pp_gain=0.005):
    uv = flat_towel_uv()
    del uv["corner2"], uv["corner3"]
    return FakeWorld(fabric="towel", coverage=coverage, uv=uv, gain={"fling": 0.0, "pick_place": pp_gain})


def _seed_without_eq3_flings(p_fling, n):
    # The tree draws from default_rng(seed): a seed whose first n draws are all quasi-static.
    return next(seed for seed in range(1000) if (np.random.default_rng(seed).random(n) >= p_fling).all())


def test_stalled_pick_and_place_escapes_to_a_fling_below_s2():
    # At 0.78 Eq. 3 draws a fling with P = 0.02; three pulls gaining nothing trigger one.
    seed = _seed_without_eq3_flings(0.02, 8)
    world = _towel_two_corners_hidden(0.78, pp_gain=0.0)
    run_tree(build(world, seed=seed, max_actions=8), world)
    assert skills_called(world) == ["pick_place"] * 3 + ["fling"] + ["pick_place"] * 3 + ["fling"]
    assert [r.primitive for r in BB.get(ACTION_LOG_KEY)] == skills_called(world)
    world2 = _towel_two_corners_hidden(0.78, pp_gain=0.0)
    run_tree(build(world2, seed=seed, max_actions=8, stall_escape=StallEscapeConfig(enabled=False)), world2)
    assert skills_called(world2) == ["pick_place"] * 8


def test_stall_escape_above_s2_by_default_and_not_when_configured_off():
    # Above S2 (P(fling) = 0.01) a towel with an edge turned under stalls under pulls: the escape
    # flings it by an edge; below_s2_only keeps the pulls going there.
    world = _towel_two_corners_hidden(0.85)
    run_tree(build(world, seed=0, max_actions=8), world)
    assert skills_called(world) == ["pick_place"] * 3 + ["fling"] + ["pick_place"] * 3 + ["fling"]
    world2 = _towel_two_corners_hidden(0.85)
    run_tree(build(world2, seed=0, max_actions=8, stall_escape=StallEscapeConfig(below_s2_only=True)), world2)
    assert skills_called(world2) == ["pick_place"] * 8


def test_stall_escape_is_towel_only_by_default_and_not_in_baselines():
    seed = _seed_without_eq3_flings(0.02, 5)
    world = FakeWorld(coverage=0.78, uv={}, gain={"fling": 0.0, "pick_place": 0.0, "pick_drag": 0.0})
    run_tree(build(world, seed=seed, max_actions=5), world)
    assert "fling" not in skills_called(world)  # the T-shirt keeps Eq. 3 alone
    world2 = _towel_two_corners_hidden(0.78, pp_gain=0.0)
    cfg = TreeConfig(seed=0, unfold=UnfoldConfig(policy=PrimitivePolicyConfig(mode="pp"), max_actions=5))
    run_tree(unfold(fabric="towel", config=cfg, leaves=fake_leaves(world2), perception=fake_perception(world2)),
             world2)
    assert skills_called(world2) == ["pick_place"] * 5


def test_towel_gate_takes_two_missed_corners_from_a_rectangular_outline():
    # The fake mask is a 44 x 30 px rectangle whose corners lie 2-6 px from the detected ones.
    world = _towel_two_corners_hidden(0.92)
    run_tree(build(world), world)
    assert world.calls == []
    # Below the flat bar, or with the outline off, the corners must be detected.
    world2 = _towel_two_corners_hidden(0.85)
    run_tree(build(world2, max_actions=2), world2)
    assert len(world2.calls) == 2
    world3 = _towel_two_corners_hidden(0.92)
    run_tree(build(world3, max_actions=2, flat_gate=FlatGateConfig(outline_rectangularity=None)), world3)
    assert len(world3.calls) == 2
