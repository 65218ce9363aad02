import pytest

from kinematics.errors import ConfigError
from sim.cloth import ClothParams
from sim.garments import TowelSpec
from sim.statics import StaticsConfig, cantilever, hang

QUICK = StaticsConfig(physics_hz=240.0, settle_s=1.5)


@pytest.mark.parametrize("overhang", [0.0, -0.05, 0.4])
def test_overhang_outside_the_garment_is_a_config_error(overhang):
    with pytest.raises(ConfigError, match="overhang_m"):
        cantilever(TowelSpec(), ClothParams(), overhang)


@pytest.mark.parametrize("bad", [dict(physics_hz=60.0), dict(settle_s=0.0), dict(patch_radius_m=-0.01)])
def test_bad_statics_config_is_a_config_error(bad):
    with pytest.raises(ConfigError):
        StaticsConfig(**bad)


@pytest.mark.slow
def test_stiffer_bending_springs_hold_the_overhang_up():
    soft = cantilever(TowelSpec(), ClothParams(), 0.10, config=QUICK)
    stiff = cantilever(TowelSpec(), ClothParams(bending_stiffness=0.16), 0.10, config=QUICK)
    assert 0.0 < stiff.tip_drop_m < soft.tip_drop_m - 0.01
    assert abs(soft.slid_m) < 0.01 and abs(stiff.slid_m) < 0.01


@pytest.mark.slow
def test_hanging_towel_stretches_a_few_percent_under_its_own_weight():
    r = hang(TowelSpec(), ClothParams(), config=QUICK)
    assert 0.0 < r.strain < 0.10
