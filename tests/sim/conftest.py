import pytest

from sim.garments import TowelSpec
from sim.world import PybulletWorld, WorldConfig


@pytest.fixture(scope="module")
def towel_world():
    """One towel world per test module; tests that disturb it put the cloth back flat."""
    w = PybulletWorld(WorldConfig(garment=TowelSpec()))
    yield w
    w.close()
