"""Issue #4's claims in the real pybullet dry-run, on a few seeds (the 10-seed figures come from
``python -m benchmarks.skills``). Grasp pixels come from the simulator's ground truth. The fling's
coverage claim is in ``test_fling_pybullet.py``."""
import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from benchmarks.skills import fold_trial, make_rig, observe, pick_place_trial, run_leaf
from skills.fling import Fling
from skills.params import SKILL_RESULT_KEY, LineGraspParams

pytestmark = pytest.mark.slow


def test_pick_place_puts_the_picked_point_within_3cm_of_the_place_point():
    trials = [pick_place_trial(seed) for seed in (0, 1)]
    for t in trials:
        assert t.status == "SUCCESS", t
        assert t.error_m <= 0.03, t


def test_fold_of_a_flat_towel_along_its_midline_mirrors_the_halves():
    # 90 % of the folded half's vertices within 3 cm of their mirror partners; the worst few (at
    # the pinched corners) sit ~3.5 cm off, so the bound is on the 90th percentile.
    for seed in (0, 1):
        t = fold_trial(seed)
        assert t.status == "SUCCESS", t
        assert t.mean_error_m <= 0.02, t
        assert t.p90_error_m <= 0.03, t


def test_pick_drag_on_a_tucked_sleeve_pins_one_point_and_drags_the_other_outward():
    # The coverage comparison with pick & place (benchmark: drag ahead on 7 of 10 seeds, mean
    # 0.692 vs 0.653, mean gain over the start ~0) is not asserted here: the states now reproduce
    # bit for bit (each is generated in a fresh process), but a self-colliding run inside this test
    # process depends on what the process simulated before, and single-seed outcomes flip. This pins
    # the mechanics in the real world: both grasps catch cloth, the drag runs to a target the drag
    # distance out along centre -> point, and the arms track it within 1 cm (that the holder's
    # joints stay fixed is checked in test_leaves_fake.py).
    from benchmarks.skills import tucked_grasp
    from sim.states import InitialStates
    from skills.pick_drag import PickDrag
    rig = make_rig("tshirt")
    try:
        w = rig.world
        InitialStates().apply(w, "tucked_sleeve", 1)
        frame, mask = observe(w)
        centre_px, drag_px, _ = tucked_grasp(w, frame, mask)
        a, b = np.array(centre_px), np.array(drag_px)
        d = b - a
        py_trees.blackboard.Blackboard.set("/params/pd", LineGraspParams(
            tuple((a + b) / 2), float(np.arctan2(d[1], d[0])), float(np.linalg.norm(d))))
        leaf = PickDrag("pick_drag", "/params/pd")
        status, res, _ = run_leaf(leaf, rig)
        assert status == Status.SUCCESS and res.caught_cloth, res
        plan = leaf.last_plan
        worst = {}
        for s in leaf.tracking:
            worst[s.phase] = max(worst.get(s.phase, 0.0), s.error_m)
        # the drag is what this test is about; a CI run on a freshly generated state once saw 0.55 m
        # somewhere in the plan, so every phase's worst error is in the message
        assert worst.get("drag", 1.0) <= 0.01, worst
        moved = plan.drag_target_m[:2] - plan.grasp_m[plan.dragger][:2]
        assert np.linalg.norm(moved) == pytest.approx(plan.drag_distance_m, abs=0.01)
        assert plan.drag_distance_m >= 0.05
    finally:
        rig.close()


def test_unreachable_pixel_fails_before_any_motion_in_pybullet():
    rig = make_rig("towel")
    try:
        w = rig.world
        observe(w)
        q0 = w.joint_positions_rad()
        # the image's right edge, middle row: 2 cm from the right base, inside its reach hole
        py_trees.blackboard.Blackboard.set("/params/fling", LineGraspParams((560.0, 240.0), 0.0, 150.0))
        status, res, _ = run_leaf(Fling("fling", "/params/fling"), rig)
        assert status == Status.FAILURE and res.reason.startswith("unreachable"), res
        assert np.allclose(w.joint_positions_rad(), q0, atol=1e-6) and w.time_s() == 0.0
    finally:
        rig.close()


def test_terminate_mid_fling_opens_both_grippers_and_leaves_the_arms_still():
    rig = make_rig("towel")
    try:
        w = rig.world
        from sim.states import InitialStates
        InitialStates().apply(w, "flat", 0)
        kp = w.keypoint_positions_m()
        from benchmarks.skills import line_params
        observe(w)
        py_trees.blackboard.Blackboard.set("/params/fling", line_params(w, kp["corner1"], kp["corner2"]))
        leaf = Fling("fling", "/params/fling")
        leaf.setup(**rig.deps)
        for _ in range(600):
            leaf.tick_once()
            if w.is_holding("left") and w.is_holding("right") and w.busy:
                break
        for _ in range(10):  # into the lift, cloth in hand
            leaf.tick_once()
        assert leaf.status == Status.RUNNING and w.busy
        leaf.stop(Status.INVALID)
        assert not w.busy and not w.is_holding("left") and not w.is_holding("right")
        q = w.joint_positions_rad()
        w.hold(0.3, until_settled=False)
        while w.step():
            pass
        assert np.max(np.abs(w.joint_positions_rad() - q)) < 0.01
        assert py_trees.blackboard.Blackboard.get(SKILL_RESULT_KEY).reason.startswith("interrupted")
    finally:
        rig.close()


def test_two_arm_pick_place_pulls_both_ends_of_an_edge_out_together():
    # Flat towel: both corners of the world +y edge carried 5 cm further out by both arms at once;
    # each lands within 3 cm of its place and the edge between them goes with them.
    from benchmarks.skills import pixel_of
    from sim.states import InitialStates
    from skills.params import PickPlaceParams
    from skills.pick_place import PickPlace
    rig = make_rig("towel")
    try:
        w = rig.world
        InitialStates().apply(w, "flat", 0)
        nodes = w.cloth_nodes_m()
        kp = w.garment.keypoints
        c1, c2 = nodes[kp["corner1"]].copy(), nodes[kp["corner2"]].copy()
        inset = np.array([0.0, -0.02, 0.0])
        out = np.array([0.0, 0.05, 0.0])
        picks = [c1 + inset + np.array([0.02, 0, 0]), c2 + inset - np.array([0.02, 0, 0])]
        observe(w)
        py_trees.blackboard.Blackboard.set("/params/pp2", PickPlaceParams(
            pixel_of(w, picks[0]), pixel_of(w, picks[0] + out), pick2_px=pixel_of(w, picks[1]),
            place2_px=pixel_of(w, picks[1] + out), lift_m=0.03))
        leaf = PickPlace("pick_place", "/params/pp2")
        status, res, _ = run_leaf(leaf, rig)
        assert status == Status.SUCCESS and res.caught_cloth, res
        after = w.cloth_nodes_m()
        for name, start in (("corner1", c1), ("corner2", c2)):
            moved = after[kp[name]][:2] - start[:2]
            assert abs(moved[1] - 0.05) < 0.03 and abs(moved[0]) < 0.03, (name, moved)
        edge = [i for i in range(len(nodes)) if abs(nodes[i][1] - c1[1]) < 1e-6]
        assert np.median(after[edge, 1] - nodes[edge, 1]) > 0.025  # the edge came out, not just its ends
    finally:
        rig.close()
