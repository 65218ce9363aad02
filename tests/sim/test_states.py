import numpy as np
import pytest

from sim.coverage import camera_coverage
from sim.errors import UnknownName
from sim.garments import TowelSpec, TShirtSpec
from kinematics.errors import ConfigError
from sim.states import InitialStates, StateCache, StateConfig, StateGenerator, states_for
from sim.world import PybulletWorld, WorldConfig, stability_problem


def _stow_arms(world):
    """Turn both arms' shoulders away from the table so the overhead camera sees only cloth."""
    q = world.dual_arm.q_home_rad.copy()
    q[0] += np.pi
    q[7] += np.pi
    world.set_joint_positions_rad(q)


@pytest.fixture(scope="module")
def towel_states(towel_world, tmp_path_factory):
    """Towel states made once through the cache; {name: (GeneratedState, overhead frame, mesh coverage)}."""
    states = InitialStates(StateCache(tmp_path_factory.mktemp("states")))
    _stow_arms(towel_world)
    out = {}
    for name, seed in (("flat", 1), ("crumpled", 0), ("mild", 0), ("mild", 2)):
        st = states.apply(towel_world, name, seed)
        out[(name, seed)] = (st, towel_world.capture("overhead"), towel_world.mesh_coverage())
    return states, out


@pytest.mark.slow
def test_states_hit_their_coverage_targets_and_are_stable(towel_states):
    _, out = towel_states
    cov = {k: v[2] for k, v in out.items()}
    assert cov[("flat", 1)] > 0.98
    assert cov[("crumpled", 0)] <= 0.3
    assert 0.7 <= cov[("mild", 0)] <= 0.95 and 0.7 <= cov[("mild", 2)] <= 0.95
    for st, _, _ in out.values():
        assert stability_problem(st.nodes_m) == ""
        assert not st.from_cache


@pytest.mark.slow
def test_same_seed_same_state_different_seed_different(towel_world, towel_states):
    states, _ = towel_states
    again, cov = StateGenerator().generate_fresh(towel_world, "crumpled", 0)
    stored, stored_cov = states.cache.load(towel_world, "crumpled", 0)
    np.testing.assert_array_equal(again, stored)
    assert cov == stored_cov
    mild0, mild2 = states.cache.load(towel_world, "mild", 0)[0], states.cache.load(towel_world, "mild", 2)[0]
    assert np.abs(mild0 - mild2).max() > 0.01


@pytest.mark.slow
def test_cache_hit_restores_the_stored_nodes(towel_world, towel_states):
    states, out = towel_states
    st = states.apply(towel_world, "crumpled", 0)
    assert st.from_cache
    np.testing.assert_allclose(st.nodes_m, out[("crumpled", 0)][0].nodes_m, atol=0.01)
    assert st.coverage == out[("crumpled", 0)][0].coverage


def test_cache_key_changes_with_garment(towel_world, tmp_path):
    cache = StateCache(tmp_path)
    with PybulletWorld(WorldConfig(garment=TowelSpec(width_m=0.45))) as other:
        assert cache.key(towel_world, "flat", 0) != cache.key(other, "flat", 0)
    assert cache.key(towel_world, "flat", 0) != cache.key(towel_world, "flat", 1)
    assert cache.load(towel_world, "flat", 0) is None


@pytest.mark.slow
def test_observed_coverage_agrees_with_mesh_coverage(towel_states):
    _, out = towel_states
    for (name, seed), (st, frame, mesh_cov) in out.items():
        bases = [(-0.6, 0.0, 0.12), (0.6, 0.0, 0.12)]  # stowed arms: only their bases are in view
        seen = camera_coverage(frame, 0.2, exclude_discs_m=bases)  # flat towel is 0.5 x 0.4 m
        assert abs(seen - mesh_cov) < 0.03, (name, seed, seen, mesh_cov)


def test_unknown_state_names_the_valid_ones(towel_world):
    with pytest.raises(UnknownName, match="crumpled"):
        InitialStates(StateCache("/nonexistent")).apply(towel_world, "tucked_sleeve", 0)
    assert "tucked_sleeve" not in states_for("towel") and "tucked_sleeve" in states_for("tshirt")


def _below_fraction(nodes, lower, upper, radius_m=0.02):
    """Of the ``lower`` nodes that have ``upper`` nodes within ``radius_m`` in xy, the fraction
    lying beneath the nearest of them."""
    below = total = 0
    for i in lower:
        d = np.linalg.norm(nodes[upper, :2] - nodes[i, :2], axis=1)
        if d.min() < radius_m:
            total += 1
            below += nodes[i, 2] < nodes[upper[np.argmin(d)], 2]
    return below / total if total else 0.0, total


@pytest.mark.slow
def test_tucked_sleeve_lies_under_the_body():
    with PybulletWorld(WorldConfig(garment=TShirtSpec())) as w:
        # In a fresh process, as the executive's states are: in this one the self-colliding result
        # depends on what the tests before it simulated (it failed after tests/sim/test_tangles.py).
        nodes, cov = StateGenerator().generate_fresh(w, "tucked_sleeve", 1)
        assert cov >= 0.75
        assert stability_problem(nodes) == ""
        flat = w.flat_nodes_m()
        half = w.garment.spec.body_width_m / 2
        body = np.flatnonzero(np.abs(flat[:, 0]) < half - 0.03)
        results = []
        for sign in (-1, 1):
            sleeve = np.flatnonzero(sign * flat[:, 0] > half + 0.05)
            results.append(_below_fraction(nodes, sleeve, body))
        tucked = [f for f, n in results if n >= 5]
        assert tucked and max(tucked) > 0.8, results


@pytest.mark.slow
def test_half_state_lands_in_its_coverage_window():
    # The paper's S1 sweep starts a T-shirt at coverage 0.5.
    with PybulletWorld(WorldConfig(garment=TShirtSpec())) as w:
        nodes, cov = StateGenerator(StateConfig(fresh_process=False)).generate_fresh(w, "half", 0)
        lo, hi = StateConfig().half_coverage
        assert lo <= cov <= hi
        assert stability_problem(nodes) == ""


def test_half_state_config_is_checked():
    with pytest.raises(ConfigError, match="half_coverage"):
        StateConfig(half_coverage=(0.6, 0.4))


def test_tucked_attempts_must_be_positive():
    with pytest.raises(ConfigError, match="tucked_max_attempts"):
        StateConfig(tucked_max_attempts=0)
