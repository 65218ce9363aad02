"""Image mask and coverage against the pybullet world's ground truth (mesh coverage, segmentation)."""
import math

import numpy as np
import pytest

from perception.coverage import CoverageEstimator, FootprintCoverageEstimator
from perception.mask import FabricMasker

from sim.garments import TowelSpec
from sim.states import StateGenerator
from sim.world import PybulletWorld, WorldConfig


@pytest.mark.slow
@pytest.mark.parametrize("state", ["flat", "crumpled"])
def test_image_coverage_matches_mesh_coverage(state):
    with PybulletWorld(WorldConfig(garment=TowelSpec())) as world:
        q = world.dual_arm.q_home_rad.copy()
        q[0] += math.pi  # turn the arms away: at home they hang over the cloth in the overhead view
        q[7] += math.pi
        world.set_joint_positions_rad(q)
        nodes, _ = StateGenerator().generate(world, state, 7)
        world.set_cloth_state(nodes)
        world.step_physics(1)
        frame = world.capture("overhead")
        truth = world.mesh_coverage()
        mask = FabricMasker().mask(frame)
        seg = frame.segmentation == world.cloth_body_id
        area = world.garment.flat_area_m2
    assert (mask & seg).sum() / (mask | seg).sum() > 0.97  # from RGB-D alone, not the segmentation
    assert FootprintCoverageEstimator(area).coverage(frame, mask) == pytest.approx(truth, abs=0.03)
    assert CoverageEstimator.from_flat_area(area, frame.camera).coverage(mask) == pytest.approx(truth, abs=0.03)
