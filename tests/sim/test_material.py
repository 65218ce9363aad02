import dataclasses

import pybullet as p
import pytest

from kinematics.errors import ConfigError
from sim.cloth import Cloth, ClothParams
from sim.garments import TowelSpec, TShirtSpec, make_mesh
from sim.material import MaterialScaling, SpringConstants, reference_edge_m, spring_constants

TODAY = SpringConstants(40.0, 0.1, 0.01)  # what every mesh loaded before the material was made resolution-aware


@pytest.mark.parametrize("spec", [TowelSpec(), TShirtSpec(), TowelSpec(width_m=0.6, height_m=0.45)])
def test_default_edge_loads_todays_constants_exactly(spec):
    assert ClothParams().springs_for(make_mesh(spec)) == TODAY


def test_reference_edges_are_the_default_meshes():
    assert reference_edge_m("towel") == 0.025 and reference_edge_m("tshirt") == 0.04


@pytest.mark.parametrize("spec", [TowelSpec(edge_m=0.0125), TShirtSpec(edge_m=0.02)])
def test_half_edge_keeps_stretch_and_damping_and_stiffens_bending_by_h_to_minus_4(spec):
    s = ClothParams().springs_for(make_mesh(spec))
    assert s.elastic_n_per_m == pytest.approx(40.0) and s.damping_n_s_per_m == pytest.approx(0.1)
    assert s.bending_n_per_m == pytest.approx(0.01 * 16.0)


def test_other_exponents_and_coarser_edges_follow_the_power_law():
    scaling = MaterialScaling(elastic_exponent=1.0, damping_exponent=-1.0, bending_exponent=-3.0)
    s = spring_constants(40.0, 0.1, 0.01, edge_m=0.05, reference_edge_m=0.025, scaling=scaling)
    assert s == pytest.approx(SpringConstants(80.0, 0.05, 0.01 / 8.0))
    assert spring_constants(40.0, 0.1, 0.01, 0.0125, 0.025, MaterialScaling.none()) == TODAY


@pytest.mark.parametrize("edge", [0.0, -0.01, float("nan"), float("inf"), None])
def test_non_positive_edge_is_a_config_error(edge):
    with pytest.raises(ConfigError, match="edge_m"):
        spring_constants(40.0, 0.1, 0.01, edge_m=edge, reference_edge_m=0.025)
    with pytest.raises(ConfigError, match="reference_edge_m"):
        spring_constants(40.0, 0.1, 0.01, edge_m=0.025, reference_edge_m=edge)


def test_non_finite_exponent_is_a_config_error():
    with pytest.raises(ConfigError, match="bending_exponent"):
        MaterialScaling(bending_exponent=float("nan"))


@pytest.mark.slow
def test_loaded_cloth_carries_the_scaled_constants():
    c = p.connect(p.DIRECT)
    try:
        p.resetSimulation(p.RESET_USE_DEFORMABLE_WORLD, physicsClientId=c)
        default = Cloth(c, make_mesh(TowelSpec()), ClothParams())
        fine = Cloth(c, make_mesh(dataclasses.replace(TowelSpec(), edge_m=0.0125)), ClothParams(),
                     scaling=MaterialScaling(bending_exponent=-3.0))
        assert default.springs == TODAY
        assert fine.springs.bending_n_per_m == pytest.approx(0.08)
        for cloth in (default, fine):
            cloth.close()
    finally:
        p.disconnect(c)
