"""Cloth as a pybullet deformable (mass-spring) soft body: material, loading, node read/write.

Material defaults: with ``springDampingAllDirections=1`` (as in pybullet's own examples) the sheet
behaves like cardboard, and bullet3's mass-spring model integrates the elastic springs explicitly
(only damping is implicit), so stiffer springs need a higher physics rate. The spring constants
are the material's at the garment kind's default mesh edge; a finer or coarser mesh loads them
scaled (``sim.material``) so it is the same material, not stiffer-bending or floppier cloth.
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from kinematics.errors import ConfigError
from sim.errors import ClothUnstable
from sim.garments import GarmentMesh
from sim.material import MaterialScaling, SpringConstants, reference_edge_m, spring_constants


@dataclass(frozen=True)
class ClothParams:
    """Mass-spring material and contact settings of one loaded garment.

    ``elastic_stiffness`` (N/m), ``damping_stiffness`` (N s/m) and ``bending_stiffness`` (N/m) are
    per-spring constants AT THE REFERENCE EDGE (``sim.material.reference_edge_m``: the default
    mesh of the garment kind); ``springs_for`` gives what a mesh of another edge loads.
    ``self_collision`` is fixed at load time (pybullet cannot change it later); it is needed only
    where layers must not pass through each other (tucked sleeves, folds), and costs speed.
    ``collision_margin_m`` must stay below ~0.3 x the mesh edge when self-collision is on."""

    elastic_stiffness: float = 40.0
    damping_stiffness: float = 0.1
    bending_stiffness: float = 0.01
    friction: float = 0.8
    collision_margin_m: float = 0.006
    self_collision: bool = False
    repulsion_stiffness: float = 0.5  # pybullet default; 50+ pushes layers through the table

    def __post_init__(self):
        for n in ("elastic_stiffness", "damping_stiffness", "friction", "collision_margin_m"):
            v = getattr(self, n)
            if not np.isfinite(v) or v <= 0:
                raise ConfigError(f"ClothParams.{n} must be positive, got {v}")
        if self.bending_stiffness < 0:
            raise ConfigError(f"ClothParams.bending_stiffness must be >= 0, got {self.bending_stiffness}")

    def springs_for(self, mesh: GarmentMesh, scaling: MaterialScaling = MaterialScaling()) -> SpringConstants:
        return spring_constants(self.elastic_stiffness, self.damping_stiffness, self.bending_stiffness,
                                mesh.spec.edge_m, reference_edge_m(mesh.kind), scaling)

    def check_mesh(self, mesh: GarmentMesh) -> None:
        if self.self_collision and self.collision_margin_m > 0.3 * mesh.spec.edge_m:
            raise ConfigError(f"collision_margin_m={self.collision_margin_m} exceeds 0.3 x edge "
                              f"({mesh.spec.edge_m} m): self-colliding cloth explodes with such margins")


class Cloth:
    """One garment loaded into a pybullet client. Node i is mesh vertex i. ``springs`` are the
    constants actually loaded (``params`` scaled to the mesh edge by ``scaling``)."""

    def __init__(self, client: int, mesh: GarmentMesh, params: ClothParams, obj_dir: Path | None = None,
                 scaling: MaterialScaling | None = None):
        params.check_mesh(mesh)
        self.client = client
        self.mesh = mesh
        self.params = params
        self.scaling = scaling if scaling is not None else MaterialScaling()
        self.springs = params.springs_for(mesh, self.scaling)
        # pybullet only loads soft bodies from files; the OBJ is a throwaway build product.
        self._tmp = None
        if obj_dir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="fabricfold_cloth_")
            obj_dir = Path(self._tmp.name)
        obj = mesh.write_obj(Path(obj_dir) / f"{mesh.kind}_{mesh.n_nodes}.obj")
        self.body_id = p.loadSoftBody(
            str(obj), basePosition=[0, 0, 0], scale=1.0, mass=mesh.spec.mass_kg,
            collisionMargin=params.collision_margin_m, useMassSpring=1, useBendingSprings=1,
            useNeoHookean=0, springElasticStiffness=self.springs.elastic_n_per_m,
            springDampingStiffness=self.springs.damping_n_s_per_m, springDampingAllDirections=0,
            springBendingStiffness=self.springs.bending_n_per_m, frictionCoeff=params.friction,
            useFaceContact=1, useSelfCollision=int(params.self_collision),
            repulsionStiffness=params.repulsion_stiffness, physicsClientId=client)
        if self.body_id < 0:
            raise ClothUnstable(f"pybullet refused to load the {mesh.kind} mesh ({mesh.n_nodes} nodes)")
        p.changeVisualShape(self.body_id, -1, rgbaColor=list(mesh.spec.rgba),
                            flags=p.VISUAL_SHAPE_DOUBLE_SIDED, physicsClientId=client)
        n = self.nodes_m().shape[0]
        if n != mesh.n_nodes:
            raise ClothUnstable(f"pybullet made {n} nodes from a {mesh.n_nodes}-vertex mesh")

    def nodes_m(self) -> np.ndarray:
        _, v = p.getMeshData(self.body_id, -1, flags=p.MESH_DATA_SIMULATION_MESH, physicsClientId=self.client)
        return np.asarray(v, dtype=float)

    def set_nodes_m(self, nodes_m: np.ndarray) -> None:
        """Teleport every node and zero their velocities (``resetMeshData`` alone keeps them)."""
        v = np.asarray(nodes_m, dtype=float)
        if v.shape != (self.mesh.n_nodes, 3) or not np.all(np.isfinite(v)):
            raise ConfigError(f"cloth state must be finite ({self.mesh.n_nodes}, 3), got {v.shape}")
        p.resetMeshData(self.body_id, vertices=v.tolist(), physicsClientId=self.client)
        p.resetBaseVelocity(self.body_id, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def close(self) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None
