"""After a missed grasp in the real dry-run the arms go back to where the skill began, so the next
overhead image shows the cloth unobstructed."""
import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from benchmarks.skills import make_rig, observe, pixel_of, run_leaf
from sim.states import InitialStates
from skills.params import PickPlaceParams
from skills.pick_place import PickPlace

pytestmark = pytest.mark.slow


def test_missed_grasp_in_pybullet_returns_the_arms_to_the_start():
    rig = make_rig("towel")
    try:
        w = rig.world
        InitialStates().apply(w, "flat", 0)
        observe(w)
        q0 = w.joint_positions_rad().copy()
        # bare table 10 cm beyond the towel's -y edge (the flat towel spans y in [-0.2, 0.2])
        pick = pixel_of(w, np.array([-0.15, -0.32, 0.0]))
        place = pixel_of(w, np.array([-0.15, -0.1, 0.0]))
        py_trees.blackboard.Blackboard.set("/params/pp", PickPlaceParams(pick, place))
        status, res, _ = run_leaf(PickPlace("pick_place", "/params/pp"), rig)
        assert status == Status.FAILURE and res.reason.startswith("no cloth grasped"), res
        assert not w.is_holding("left") and not w.is_holding("right")
        assert np.max(np.abs(w.joint_positions_rad() - q0)) < 0.02
        assert not w.busy
    finally:
        rig.close()
