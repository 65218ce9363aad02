"""How far an untouched cloth's centre of mass slides across the table under raw physics.

Nothing pushes a cloth lying on the table sideways, so its centre of mass must not travel: a
resting pile can spread, but not slide. In pybullet a self-colliding pile does, and only when
self-contact and table contact come together (without either it stays put). Bullet3's
``btSoftBody::applyRepulsionForce`` explains it: when one side of a self-contact pair touches a
rigid body, the impulse goes, doubled, to the free side along the face normal; in a crumpled pile
those normals are tilted, so the table ends up supplying a sideways push. That is why neither
garment self-collides by default. This module measures the slide (``python -m benchmarks.sim
--drift``); the world runs raw physics steps (``step_physics``), so the untouched-rest rule does
not hide it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import ConfigError
from sim.errors import ClothUnstable


@dataclass(frozen=True)
class DriftResult:
    max_drift_m: float  # largest horizontal distance of the centre of mass from where it started
    duration_s: float  # simulated time actually stepped (less than asked when the cloth broke)
    problem: str  # '' or the ClothUnstable message that ended it


def untouched_drift(world, nodes_m: np.ndarray, duration_s: float = 2.0, sample_s: float = 0.1) -> DriftResult:
    """Put the cloth at ``nodes_m`` (velocities zeroed), step raw physics for ``duration_s`` with
    nothing touching it and return how far its centre of mass slid."""
    if not duration_s > 0 or not 0 < sample_s <= duration_s:
        raise ConfigError(f"need duration_s > 0 and 0 < sample_s <= duration_s, got {duration_s}, {sample_s}")
    world.set_cloth_state(nodes_m)
    start = world.cloth_nodes_m()[:, :2].mean(axis=0)
    per_sample = max(1, round(sample_s / world.physics_dt_s))
    n_samples = max(1, round(duration_s / (per_sample * world.physics_dt_s)))
    worst, stepped, problem = 0.0, 0, ""
    for _ in range(n_samples):
        try:
            world.step_physics(per_sample)
        except ClothUnstable as e:
            problem = str(e)
            break
        stepped += per_sample
        worst = max(worst, float(np.linalg.norm(world.cloth_nodes_m()[:, :2].mean(axis=0) - start)))
    return DriftResult(worst, stepped * world.physics_dt_s, problem)
