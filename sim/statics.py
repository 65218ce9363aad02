"""Static material tests of a garment mesh, in a bare pybullet scene of their own (no arms, no world).

They measure the cloth as a material, independently of any manipulation episode, so a mesh
resolution's material can be calibrated on them and the episodes kept for validation:

- ``cantilever``: the garment lying flat, pushed ``overhang_m`` over a table edge along +x (a
  Peirce-style bending-length test): how far the overhang's free edge drops below the table top.
  Bending springs are all that hold the overhang up, so this measures bending.
- ``hang``: the garment hanging from its whole top edge (every top-row node fixed): the mean strain
  of its height under its own weight. Measures stretch.
- ``corner_hang``: hanging from the 2 cm patches at its two top corners: how far the top edge's
  middle sags below the corners. Stretch, bending and the fixed patch size together.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from kinematics.errors import ConfigError
from sim.cloth import Cloth, ClothParams
from sim.errors import ClothUnstable, SimError
from sim.garments import GarmentSpec, make_mesh
from sim.material import MaterialScaling


@dataclass(frozen=True)
class StaticsConfig:
    """``physics_hz`` as the world would run that mesh (240 Hz default mesh, 480 Hz at half the
    edge); ``settle_s`` of physics before the measurement; ``rest_lift_m`` the flat start's height
    above the table (the world's own)."""

    physics_hz: float = 240.0
    settle_s: float = 3.0
    rest_lift_m: float = 0.002
    hang_height_m: float = 1.0
    patch_radius_m: float = 0.02

    def __post_init__(self):
        if not 120.0 <= self.physics_hz <= 2000.0:
            raise ConfigError(f"StaticsConfig.physics_hz must be in [120, 2000], got {self.physics_hz}")
        for n in ("settle_s", "hang_height_m", "patch_radius_m"):
            v = getattr(self, n)
            if not np.isfinite(v) or v <= 0:
                raise ConfigError(f"StaticsConfig.{n} must be positive, got {v}")


@dataclass(frozen=True)
class CantileverResult:
    overhang_m: float
    tip_drop_m: float        # table-top rest height minus the free edge's mean height
    slid_m: float            # how far the part on the table moved towards the edge (should be ~0)
    drop_change_m: float     # tip drop change over the last 0.5 s (~0 once static)
    nodes: int


@dataclass(frozen=True)
class HangResult:
    strain: float            # (top-row to bottom-row height) / flat height - 1
    bottom_depth_m: float    # top row's height minus the bottom row's
    nodes: int


@dataclass(frozen=True)
class CornerHangResult:
    mid_sag_m: float         # corners' height minus the top edge's middle node's
    bottom_depth_m: float    # corners' height minus the lowest node's
    nodes: int


class _Scene:
    """A pybullet client with the deformable world, gravity and, optionally, a table whose top is
    z = 0 and whose +x side ends at x = 0."""

    def __init__(self, config: StaticsConfig, table: bool):
        self.config = config
        self.client = p.connect(p.DIRECT)
        if self.client < 0:
            raise SimError("could not connect to pybullet")
        c = self.client
        p.resetSimulation(p.RESET_USE_DEFORMABLE_WORLD, physicsClientId=c)
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setTimeStep(1.0 / config.physics_hz, physicsClientId=c)
        if table:
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[1.0, 1.0, 0.1], physicsClientId=c)
            body = p.createMultiBody(0, col, -1, basePosition=[-1.0, 0.0, -0.1], physicsClientId=c)
            p.changeDynamics(body, -1, lateralFriction=0.8, physicsClientId=c)
        self.cloth: Cloth | None = None

    def load(self, spec: GarmentSpec, params: ClothParams, scaling: MaterialScaling | None, nodes_m) -> Cloth:
        self.cloth = Cloth(self.client, make_mesh(spec), params, scaling=scaling)
        self.cloth.set_nodes_m(nodes_m)
        return self.cloth

    def fix(self, nodes) -> None:
        for i in nodes:
            p.createSoftBodyAnchor(self.cloth.body_id, int(i), -1, -1, physicsClientId=self.client)

    def settle(self) -> tuple[np.ndarray, np.ndarray]:
        """Step ``settle_s``; the nodes 0.5 s before the end and at the end."""
        n = round(self.config.settle_s * self.config.physics_hz)
        earlier = max(0, n - round(0.5 * self.config.physics_hz))
        before = self.cloth.nodes_m()
        for i in range(n):
            if i == earlier:
                before = self.cloth.nodes_m()
            p.stepSimulation(physicsClientId=self.client)
        nodes = self.cloth.nodes_m()
        if not np.all(np.isfinite(nodes)) or np.abs(nodes).max() > 5.0:
            raise ClothUnstable(f"{self.cloth.mesh.kind} exploded in a static test")
        return before, nodes

    def close(self) -> None:
        if self.cloth is not None:
            self.cloth.close()
        p.disconnect(self.client)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _flat(spec: GarmentSpec) -> np.ndarray:
    return np.array(make_mesh(spec).vertices_m, dtype=float)


def _row(v: np.ndarray, axis: int, side: float, tol_m: float) -> np.ndarray:
    """Nodes on the garment's extreme ``side`` (+1 max, -1 min) along ``axis`` of the flat mesh."""
    x = v[:, axis] * side
    return np.flatnonzero(x >= x.max() - tol_m)


def cantilever(spec: GarmentSpec, params: ClothParams, overhang_m: float, scaling: MaterialScaling | None = None,
               config: StaticsConfig = StaticsConfig()) -> CantileverResult:
    flat = _flat(spec)
    span = flat[:, 0].max() - flat[:, 0].min()
    if not 0 < overhang_m < 0.6 * span:
        raise ConfigError(f"overhang_m must be in (0, {0.6 * span:.3f}) for this garment, got {overhang_m}")
    start = flat + [overhang_m - flat[:, 0].max(), 0.0, config.rest_lift_m]
    tip = _row(flat, 0, +1.0, 1e-6)
    inner = np.flatnonzero(start[:, 0] < -0.5 * (span - overhang_m))  # well back from the edge
    with _Scene(config, table=True) as s:
        s.load(spec, params, scaling, start)
        before, nodes = s.settle()

    def drop(v):
        return float(np.median(v[inner, 2])) - float(v[tip, 2].mean())

    return CantileverResult(overhang_m, drop(nodes), float(nodes[inner, 0].mean() - start[inner, 0].mean()),
                            drop(nodes) - drop(before), len(flat))


def _hanging_start(flat: np.ndarray, config: StaticsConfig) -> np.ndarray:
    """The flat mesh turned to hang in the x-z plane, its top (max y) edge at ``hang_height_m``."""
    v = np.zeros_like(flat)
    v[:, 0] = flat[:, 0]
    v[:, 2] = config.hang_height_m - (flat[:, 1].max() - flat[:, 1])
    return v


def hang(spec: GarmentSpec, params: ClothParams, scaling: MaterialScaling | None = None,
         config: StaticsConfig = StaticsConfig()) -> HangResult:
    flat = _flat(spec)
    height = flat[:, 1].max() - flat[:, 1].min()
    top, bottom = _row(flat, 1, +1.0, 1e-6), _row(flat, 1, -1.0, 1e-6)
    with _Scene(config, table=False) as s:
        s.load(spec, params, scaling, _hanging_start(flat, config))
        s.fix(top)
        _, nodes = s.settle()
    depth = float(nodes[top, 2].mean() - nodes[bottom, 2].mean())
    return HangResult(depth / height - 1.0, depth, len(flat))


def corner_hang(spec: GarmentSpec, params: ClothParams, scaling: MaterialScaling | None = None,
                config: StaticsConfig = StaticsConfig()) -> CornerHangResult:
    flat = _flat(spec)
    top = _row(flat, 1, +1.0, 1e-6)
    corners = [top[np.argmin(flat[top, 0])], top[np.argmax(flat[top, 0])]]
    mid = top[np.argmin(np.abs(flat[top, 0] - flat[corners, 0].mean()))]
    start = _hanging_start(flat, config)
    patch = np.unique(np.concatenate([np.flatnonzero(np.linalg.norm(flat - flat[c], axis=1) <= config.patch_radius_m)
                                      for c in corners]))
    with _Scene(config, table=False) as s:
        s.load(spec, params, scaling, start)
        s.fix(patch)
        _, nodes = s.settle()
    corner_z = float(nodes[corners, 2].mean())
    return CornerHangResult(corner_z - float(nodes[mid, 2]), corner_z - float(nodes[:, 2].min()), len(flat))
