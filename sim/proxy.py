"""Scripted proxy grippers: invisible, collision-free points that hold a patch of cloth nodes.

Used to make initial cloth states without planning arm motions. A proxy is a mass-0 body with a
collision shape (pybullet anchors need one) filtered out of every collision.
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from sim.errors import SimError


def min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s ** 3 * (10 - 15 * s + 6 * s ** 2)


class ProxyGripper:
    """Grabs the nodes within ``radius_m`` of a point (at least ``min_nodes``) and moves them."""

    def __init__(self, world, radius_m: float = 0.02, min_nodes: int = 3):
        self.world = world
        self.radius_m = radius_m
        self.min_nodes = min_nodes
        c = world.client
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=0.005, physicsClientId=c)
        self.body = p.createMultiBody(0, shape, -1, basePosition=[0, 0, -1.0], physicsClientId=c)
        p.setCollisionFilterGroupMask(self.body, -1, 0, 0, physicsClientId=c)
        self._anchors: list[int] = []
        self.nodes: np.ndarray = np.zeros(0, dtype=int)
        self.position_m = np.array([0.0, 0.0, -1.0])

    def grab_node(self, node: int) -> int:
        """Put the proxy on ``node`` and anchor the patch around it; returns the patch size."""
        if self._anchors:
            raise SimError("proxy already holds cloth")
        nodes = self.world.cloth_nodes_m()
        centre = nodes[node]
        d = np.linalg.norm(nodes - centre, axis=1)
        patch = np.flatnonzero(d <= self.radius_m)
        if len(patch) < self.min_nodes:
            patch = np.argsort(d)[: self.min_nodes]
        self._move_to(centre)
        c = self.world.client
        self._anchors = [p.createSoftBodyAnchor(self.world.cloth_body_id, int(i), self.body, -1, physicsClientId=c)
                         for i in patch]
        self.nodes = patch
        return len(patch)

    def _move_to(self, pos) -> None:
        self.position_m = np.asarray(pos, dtype=float)
        p.resetBasePositionAndOrientation(self.body, self.position_m.tolist(), [0, 0, 0, 1],
                                          physicsClientId=self.world.client)

    def release(self) -> None:
        for a in self._anchors:
            p.removeConstraint(a, physicsClientId=self.world.client)
        self._anchors = []
        self.nodes = np.zeros(0, dtype=int)

    def remove(self) -> None:
        self.release()
        p.removeBody(self.body, physicsClientId=self.world.client)


def move_together(world, moves, duration_s: float) -> None:
    """Move several proxies at once along min-jerk straight lines: ``moves`` is [(proxy, target)]."""
    starts = [(px, px.position_m.copy(), np.asarray(tgt, dtype=float)) for px, tgt in moves]
    n = max(1, round(duration_s / world.physics_dt_s))
    for k in range(1, n + 1):
        s = min_jerk(k / n)
        for px, a, b in starts:
            px._move_to(a + (b - a) * s)
        world.step_physics(1)
