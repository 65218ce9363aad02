"""The fling benchmark's oracle grasp points for towel corners (``benchmarks.skills``)."""
import numpy as np
import pytest

from benchmarks.skills import CORNER_GRASP_OFFSET_M, adjacent_corner_pair, corner_grasp_points, make_rig, visible_nodes
from sim.states import InitialStates

pytestmark = pytest.mark.slow


def test_a_covered_corner_is_grasped_at_the_nearest_uncovered_node():
    rig = make_rig("towel")
    try:
        w = rig.world
        InitialStates().apply(w, "crumpled", 9)  # corner1 lies under another layer of the pile
        seen = visible_nodes(w)
        grasps = corner_grasp_points(w)
        nodes, flat, kp = w.cloth_nodes_m(), w.flat_nodes_m(), w.garment.keypoints
        for name, (point, offset) in grasps.items():
            i = kp[name]
            j = int(np.argmin(np.linalg.norm(nodes - point, axis=1)))
            if seen[i]:
                assert offset == 0.0 and j == i, name
            else:
                # offset: how far the nearest uncovered node is from the corner on the flat towel
                d = np.linalg.norm(flat[seen][:, :2] - flat[i, :2], axis=1)
                assert offset == pytest.approx(d.min()), name
                if offset <= CORNER_GRASP_OFFSET_M:  # grasped there
                    assert seen[j] and offset == pytest.approx(np.linalg.norm(flat[j, :2] - flat[i, :2])), name
                else:  # too far to stand for the corner: the corner's own position
                    assert j == i, name
        assert not seen[kp["corner1"]] and grasps["corner1"][1] > CORNER_GRASP_OFFSET_M
        # corner3 is turned just under: grasped one ring in
        assert not seen[kp["corner3"]] and 0 < grasps["corner3"][1] <= CORNER_GRASP_OFFSET_M
        a, b = adjacent_corner_pair(w, prefer_long_edge=True, grasps=grasps)
        # all four corners lie within 13 cm of each other, so no pair passes the two-arm validity
        # mask; the ranking then prefers a pair with both corners graspable near the corner
        assert max(grasps[a][1], grasps[b][1]) <= CORNER_GRASP_OFFSET_M, (a, b, grasps)
    finally:
        rig.close()
