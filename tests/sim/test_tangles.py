from pathlib import Path

import numpy as np
import pytest

from kinematics.errors import ConfigError
from sim.cloth import ClothParams
from sim.garments import TShirtSpec
from sim.garments import boundary_nodes, mesh_edges
from sim.tangles import thread_report
from sim.world import PybulletWorld, WorldConfig

# A crumpled T-shirt made by generator v4 (seed 1, 6 mm / 0.5 self-contact): 12 of its stretched
# edges pass through other layers of the shirt.
THREADED_PILE = Path(__file__).parent / "fixtures" / "tshirt_v4_crumpled_seed1.npy"


def _two_sheets():
    """A flat triangle at z = 0 and a separate edge (nodes 3, 4) that can be put through it."""
    rest = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, 0.5], [0.2, 0.2, 1.0]], float)
    tris = np.array([[0, 1, 2], [3, 4, 0]])
    return rest, tris


def test_a_stretched_edge_through_another_triangle_is_threaded():
    rest, tris = _two_sheets()
    nodes = rest.copy()
    nodes[3] = [0.2, 0.2, -0.5]  # node 3 pulled through the first triangle: edge 3-4 three times as long
    report = thread_report(nodes, tris, rest)
    assert report.threaded_edges >= 1
    assert report.max_strain == pytest.approx(2.0)


def test_an_edge_stretched_beside_the_sheet_or_piercing_unstretched_is_not_counted():
    rest, tris = _two_sheets()
    beside = rest.copy()
    beside[3] = [2.0, 2.0, -0.5]
    assert thread_report(beside, tris, rest).threaded_edges == 0
    assert thread_report(rest, tris, rest, min_strain=0.3).stretched_edges == 0


def test_mesh_edges_are_unique_and_bad_input_raises():
    rest, tris = _two_sheets()
    assert len(mesh_edges(tris)) == 6
    with pytest.raises(ConfigError, match="rest nodes"):
        thread_report(rest[:4], tris, rest)
    with pytest.raises(ConfigError, match="finite"):
        thread_report(np.full_like(rest, np.nan), tris, rest)


@pytest.mark.slow
def test_an_untouched_threaded_pile_is_at_rest_after_untouched_rest_s():
    # The failure: with nothing touching it, a threaded pile's self-contact never lets its nodes
    # drop below the settle speed, so physics ran on and the pile crawled (fold_tshirt seed 0: the
    # shirt slid 0.5 m in 1.2 s during an approach, over the table's front edge, and hung down).
    # The lever is for self-colliding cloth (no longer the T-shirt's default, see default_cloth_params).
    nodes = np.load(THREADED_PILE)
    with PybulletWorld(WorldConfig(garment=TShirtSpec(), cloth=ClothParams(self_collision=True))) as w:
        w.set_cloth_state(nodes)
        steps0 = w.n_physics_steps
        w.hold(w.config.untouched_rest_s + 0.1, until_settled=False)
        while w.step():
            pass
        assert w.cloth_settled
        at_rest = w.cloth_nodes_m()
        w.hold(1.0, until_settled=False)
        while w.step():
            pass
        stepped_s = (w.n_physics_steps - steps0) * w.physics_dt_s
        assert stepped_s <= w.config.untouched_rest_s + w.control_period_s, "physics went on after the rest time"
        np.testing.assert_array_equal(w.cloth_nodes_m(), at_rest)


def test_untouched_rest_must_be_positive():
    with pytest.raises(ConfigError, match="untouched_rest_s"):
        WorldConfig(garment=TShirtSpec(), untouched_rest_s=0.0)


def test_boundary_nodes_leave_out_the_inner_node_of_a_grid():
    # 3 x 3 nodes, row-major; node 4 is the only one inside.
    tris = np.array([[r * 3 + c, r * 3 + c + 1, r * 3 + c + 4] for r in range(2) for c in range(2)]
                    + [[r * 3 + c, r * 3 + c + 4, r * 3 + c + 3] for r in range(2) for c in range(2)])
    edges, counts = mesh_edges(tris, return_counts=True)
    assert len(edges) == 16 and counts.max() == 2
    assert boundary_nodes(tris).tolist() == [0, 1, 2, 3, 5, 6, 7, 8]
