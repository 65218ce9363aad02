import numpy as np
import pytest

from kinematics.errors import ConfigError
from sim.errors import UnknownName
from sim.garments import TShirtSpec, make_mesh
from sim.states import StateCache, StateConfig, StateGenerator, TuckFallbackConfig, sleeve_under_fraction
from sim.world import PybulletWorld, WorldConfig, stability_problem


@pytest.fixture(scope="module")
def flat_shirt():
    spec = TShirtSpec()
    return spec, np.asarray(make_mesh(spec).vertices_m, dtype=float)


def _left_sleeve_onto_body(spec, flat, dz_m):
    """The left sleeve's nodes moved onto body nodes' xy, ``dz_m`` above (+) or below (-) them."""
    half = spec.body_width_m / 2
    sleeve = np.flatnonzero(flat[:, 0] < -(half + 0.05))
    body = np.flatnonzero(np.abs(flat[:, 0]) < half - 0.03)
    nodes = flat.copy()
    picks = body[np.linspace(0, len(body) - 1, len(sleeve)).astype(int)]
    nodes[sleeve, :2] = flat[picks, :2]
    nodes[sleeve, 2] = flat[picks, 2] + dz_m
    return nodes


def test_flat_shirt_has_no_sleeve_under_its_body(flat_shirt):
    spec, flat = flat_shirt
    assert sleeve_under_fraction(flat, flat, spec, "left") == 0.0
    assert sleeve_under_fraction(flat, flat, spec, "right") == 0.0


def test_a_sleeve_counts_as_under_only_when_it_lies_below_the_body(flat_shirt):
    spec, flat = flat_shirt
    below = _left_sleeve_onto_body(spec, flat, -0.005)
    above = _left_sleeve_onto_body(spec, flat, +0.005)
    assert sleeve_under_fraction(below, flat, spec, "left") == 1.0
    assert sleeve_under_fraction(above, flat, spec, "left") == 0.0  # lying on top is not tucked
    assert sleeve_under_fraction(below, flat, spec, "right") == 0.0


def test_under_fraction_rejects_bad_input(flat_shirt):
    spec, flat = flat_shirt
    with pytest.raises(UnknownName, match="left"):
        sleeve_under_fraction(flat, flat, spec, "middle")
    with pytest.raises(ConfigError, match="shape"):
        sleeve_under_fraction(flat[:-1], flat, spec, "left")


def test_fallback_config_is_checked():
    with pytest.raises(ConfigError, match="into_body"):
        TuckFallbackConfig(into_body=(0.7, 0.5))
    with pytest.raises(ConfigError, match="tucked_min_under_fraction"):
        StateConfig(tucked_min_under_fraction=1.5)
    with pytest.raises(ConfigError, match="tucked_fallback"):
        StateConfig(tucked_fallback=None)


def test_tucked_cache_key_moved_but_the_other_shirt_states_kept_theirs(tmp_path):
    with PybulletWorld(WorldConfig(garment=TShirtSpec())) as w:
        cache = StateCache(tmp_path)
        digest = {name: cache.key(w, name, 0).split("_")[1] for name in ("flat", "crumpled", "mild", "half",
                                                                          "tucked_sleeve")}
    # Only tucked_sleeve's generation changed: the others (crumpled piles take longest) keep one key.
    assert len({digest[n] for n in ("flat", "crumpled", "mild", "half")}) == 1
    assert digest["tucked_sleeve"] != digest["crumpled"]


@pytest.mark.slow
def test_fallback_tucks_a_sleeve_under_the_body_when_the_regular_attempt_misses():
    # Seed 5's first regular attempt tucks both sleeves and ends at coverage 0.47 (generator v5 kept
    # 0.737 after all 10 attempts); with one regular attempt the state must come from the fallback.
    config = StateConfig(tucked_max_attempts=1)
    with PybulletWorld(WorldConfig(garment=TShirtSpec())) as w:
        nodes, cov = StateGenerator(config).generate_fresh(w, "tucked_sleeve", 5)
        flat, spec = w.flat_nodes_m(), w.garment.spec
    assert cov >= config.tucked_min_coverage
    assert stability_problem(nodes) == ""
    under = max(sleeve_under_fraction(nodes, flat, spec, side) for side in ("left", "right"))
    assert under >= config.tucked_min_under_fraction
