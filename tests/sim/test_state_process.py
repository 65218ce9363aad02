import dataclasses

import numpy as np
import pytest

from kinematics.errors import ConfigError
from sim.errors import SimError
from sim.garments import TShirtSpec
from sim.state_process import generate_in_new_process
from sim.states import CrumpleConfig, StateConfig, StateGenerator
from sim.world import WorldConfig, stability_problem


@pytest.mark.slow
def test_self_colliding_tshirt_same_seed_same_state_bit_for_bit():
    # Generated twice in one process (fresh_process=False) this mild state differed by 3.6 cm
    # (pybullet carries state across worlds); in a fresh interpreter each time it must not differ
    # at all. A short settle keeps the test to a few seconds.
    from sim.world import PybulletWorld

    gen = StateGenerator(StateConfig(settle_max_s=0.5, max_attempts=1))
    with PybulletWorld(WorldConfig(garment=TShirtSpec())) as w:
        w.step_physics(50)  # give this process some history of its own
        a, cov_a = gen.generate_fresh(w, "mild", 3)
        b, cov_b = gen.generate_fresh(w, "mild", 3)
    np.testing.assert_array_equal(a, b)
    assert cov_a == cov_b
    assert stability_problem(a) == ""
    assert np.abs(a - w.flat_nodes_m()).max() > 0.03, "the mild state should have moved a flap"


def test_a_failure_in_the_child_process_is_raised_here_with_its_message():
    job = (WorldConfig(garment=TShirtSpec()), WorldConfig().arms, StateConfig(), "no_such_state", 0)
    with pytest.raises(SimError, match="no_such_state"):
        generate_in_new_process(job)


@pytest.mark.parametrize("bad", [dict(lift_m=(0.5, 0.3)), dict(radius_m=(0.0, 0.1))])
def test_bad_crumple_config_raises(bad):
    with pytest.raises(ConfigError):
        CrumpleConfig(**bad)


def test_state_config_needs_a_crumple_config_per_garment():
    with pytest.raises(ConfigError, match="crumple_tshirt"):
        StateConfig(crumple_tshirt=(0.5, 0.65))
    assert dataclasses.replace(StateConfig(), fresh_process=False).crumple_towel == CrumpleConfig()
