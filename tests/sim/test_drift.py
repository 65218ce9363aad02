from pathlib import Path

import numpy as np
import pytest

from kinematics.errors import ConfigError
from sim.drift import untouched_drift
from sim.garments import TShirtSpec
from sim.world import PybulletWorld, WorldConfig


@pytest.fixture(scope="module")
def tshirt_world():
    w = PybulletWorld(WorldConfig(garment=TShirtSpec()))
    yield w
    w.close()


def test_drift_rejects_bad_durations(tshirt_world):
    with pytest.raises(ConfigError, match="duration_s"):
        untouched_drift(tshirt_world, tshirt_world.flat_nodes_m(), duration_s=0.0)
    with pytest.raises(ConfigError, match="sample_s"):
        untouched_drift(tshirt_world, tshirt_world.flat_nodes_m(), duration_s=0.5, sample_s=1.0)


@pytest.mark.slow
def test_a_flat_shirt_does_not_slide_and_a_shirt_off_the_table_is_reported(tshirt_world):
    flat = untouched_drift(tshirt_world, tshirt_world.flat_nodes_m(), duration_s=0.5)
    assert flat.problem == "" and flat.max_drift_m < 0.002
    assert flat.duration_s == pytest.approx(0.5, abs=tshirt_world.physics_dt_s)
    beside = tshirt_world.flat_nodes_m() + np.array([1.25, 0.0, 0.0])  # mostly past the table's +x end (x = 1 m)
    off = untouched_drift(tshirt_world, beside, duration_s=1.0)
    assert "fell off the table" in off.problem and off.duration_s < 1.0


SLIDING_PILE = Path(__file__).parent / "fixtures" / "tshirt_v4_crumpled_seed2.npy"


@pytest.mark.slow
def test_the_default_tshirt_world_does_not_slide_a_pile_that_self_collision_slid(tshirt_world):
    # A crumpled pile generated with self-collision (cache v4, seed 2). Restored into a world *with*
    # self-collision it slid 45.8 cm in 2 s of raw physics in a fresh process (the figure depends on
    # what the process simulated before, so that side is not asserted here); in the default world
    # (no self-collision, see sim.world.default_cloth_params) it moved 0.7 cm.
    assert not tshirt_world.config.cloth_params.self_collision
    drift = untouched_drift(tshirt_world, np.load(SLIDING_PILE), duration_s=2.0)
    assert drift.problem == "" and drift.max_drift_m < 0.03
