import numpy as np
import pytest

from sim.cloth import ClothParams
from sim.garments import TShirtSpec
from sim.world import PybulletWorld, WorldConfig, stability_problem


def _edge_first(nodes, height_m):
    """Stand the flat cloth on its edge (rotate 80 deg about x) with its lowest node at height_m."""
    a = np.radians(80)
    y, z = nodes[:, 1], nodes[:, 2]
    out = nodes.copy()
    out[:, 1], out[:, 2] = y * np.cos(a) - z * np.sin(a), y * np.sin(a) + z * np.cos(a)
    out[:, 2] += height_m - out[:, 2].min()
    return out


@pytest.mark.slow
def test_towel_dropped_edge_first_lands_without_explosion_or_fall_through(towel_world):
    w = towel_world
    for arm in ("left", "right"):
        w.open_gripper(arm)
    w.set_cloth_state(_edge_first(w.flat_nodes_m(), 0.1))
    lowest = []
    for _ in range(45):  # 1.5 s, checking every control period
        w.step()
        lowest.append(w.cloth_nodes_m()[:, 2].min())
    w.settle(1.5)
    nodes = w.cloth_nodes_m()
    assert stability_problem(nodes, max_sink_m=0.01) == ""
    assert min(lowest) > -0.05
    assert nodes[:, 2].max() < 0.1, "the towel should lie on the table after 3 s"
    w.set_cloth_state(w.flat_nodes_m())


@pytest.mark.parametrize("self_collision, hz", [(False, 240), (True, 480)], ids=["default", "self-colliding"])
def test_tshirt_world_rests_flat_with_and_without_self_collision(self_collision, hz):
    cloth = None if not self_collision else ClothParams(self_collision=True)
    with PybulletWorld(WorldConfig(garment=TShirtSpec(), cloth=cloth)) as w:
        assert w.config.cloth_params.self_collision == self_collision and w.config.physics_rate_hz == hz
        w.hold(1.0, until_settled=True)
        while w.step():
            pass
        assert w.cloth_settled
        nodes = w.cloth_nodes_m()
        assert stability_problem(nodes, max_sink_m=0.005) == ""
        assert np.abs(nodes[:, :2] - w.flat_nodes_m()[:, :2]).max() < 0.01
        assert w.mesh_coverage() == pytest.approx(1.0, abs=0.01)
