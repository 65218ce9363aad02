"""How far an untouched cloth's centre of mass slides across the table under raw physics.

Nothing pushes a cloth lying on the table sideways, so its centre of mass must not travel: a
resting pile can spread, but not slide 0.8 m. In pybullet it does, for self-colliding cloth. What
was measured (fold_tshirt seed 0, 4th fling, forking the process at the release): the whole shirt
accelerated from the release on (~2.5 m/s^2) and reached the table's end at 1.7 m/s 0.7 s later,
during the 1 s settle hold, before the arms moved; no anchor was left, the untouched-rest rule
never engaged, and the arms played no part (arms teleported away: bit-identical result);
on a frictionless table it slid faster (2 m at 2 m/s^2), with table friction 2 it slid 18 cm;
physics at 960 or 1920 Hz or 5-200 solver iterations changed nothing; the same pile floating in
zero gravity without a table kept its centre of mass to 0.1 mm, and without self-collision it lay
still on the table. So the push needs self-contact and table contact together. Bullet 3's
``btSoftBody::applyRepulsionForce`` matches that: when the node or a corner of the face of a
self-contact pair is constrained (in contact with a rigid body), it doubles the impulse and gives
it to the free side only, along the face normal; in a crumpled pile those normals are tilted, so
the table ends up supplying a sideways push. This module measures the slide; the world runs raw
physics steps (``step_physics``), so the untouched-rest rule does not hide it.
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
