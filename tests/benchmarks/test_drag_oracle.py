"""The pick & drag benchmark's oracle drag point (``benchmarks.skills.tucked_grasp``)."""
import numpy as np
import pytest

from benchmarks.skills import make_rig, observe, predicted_catch, tucked_grasp, visible_nodes
from sim.states import InitialStates

pytestmark = pytest.mark.slow


def test_the_drag_point_is_one_whose_pinch_catches_the_sleeve_not_the_body_above_it():
    rig = make_rig("tshirt")
    try:
        w = rig.world
        # Seed 13: the visible sleeve node nearest the cuff lies beside the body's edge, 1 cm under
        # the body layer. Whatever the pinch rule makes of the nearest node, the oracle's point
        # must catch sleeve nodes only.
        InitialStates().apply(w, "tucked_sleeve", 13)
        frame, mask = observe(w)
        flat = w.flat_nodes_m()
        in_sleeve = np.abs(flat[:, 0]) > w.garment.spec.body_width_m / 2 + 0.01

        _, any_px, any_node = tucked_grasp(w, frame, mask, catch_sleeve=False)
        _, px, node = tucked_grasp(w, frame, mask)
        assert visible_nodes(w, frame)[[any_node, node]].all()
        caught = predicted_catch(w, frame, px)
        assert caught and in_sleeve[caught].all()
        assert in_sleeve[node] and np.sign(flat[node, 0]) == np.sign(flat[any_node, 0])
    finally:
        rig.close()
