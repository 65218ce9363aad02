import dataclasses

import pytest

from kinematics.errors import ConfigError
from sim.cloth import ClothParams
from sim.garments import TowelSpec
from sim.statics import StaticsConfig, cantilever, hang

COARSE = StaticsConfig(physics_hz=240.0, settle_s=2.0)
FINE = StaticsConfig(physics_hz=480.0, settle_s=2.0)


def _piece(width_m: float, height_m: float, edge_m: float = 0.025) -> TowelSpec:
    """A piece of the default towel's cloth (same mass per m^2), small enough for CI."""
    t = TowelSpec()
    density = t.mass_kg / (t.width_m * t.height_m)
    return dataclasses.replace(t, width_m=width_m, height_m=height_m, edge_m=edge_m,
                               mass_kg=density * width_m * height_m)


@pytest.mark.parametrize("overhang", [0.0, -0.05, 0.4])
def test_overhang_outside_the_garment_is_a_config_error(overhang):
    with pytest.raises(ConfigError, match="overhang_m"):
        cantilever(TowelSpec(), ClothParams(), overhang)


@pytest.mark.parametrize("bad", [dict(physics_hz=60.0), dict(settle_s=0.0), dict(patch_radius_m=-0.01)])
def test_bad_statics_config_is_a_config_error(bad):
    with pytest.raises(ConfigError):
        StaticsConfig(**bad)


@pytest.mark.slow
def test_overhang_comes_to_rest_hanging_over_the_edge():
    r = cantilever(_piece(0.30, 0.10), ClothParams(), 0.06, config=COARSE)
    # this material is limp at cloth scale: the 6 cm overhang hangs nearly straight down
    assert 0.03 < r.tip_drop_m < 0.07
    assert abs(r.drop_change_m) < 0.002 and abs(r.slid_m) < 0.005


@pytest.mark.slow
def test_half_edge_strip_stretches_like_the_default_one():
    """Stretch is the material's, not the mesh's: k * (l - l0) springs give the same tension per
    metre at any edge (an exponent of +1 on the elastic constant would double the fine strain)."""
    coarse = hang(_piece(0.10, 0.40), ClothParams(), config=COARSE)
    fine = hang(_piece(0.10, 0.40, edge_m=0.0125), ClothParams(), config=FINE)
    assert 0.005 < coarse.strain < 0.05
    assert fine.strain == pytest.approx(coarse.strain, rel=0.2)
