"""The pybullet dry-run world: dual Gen3, cloth soft bodies, cameras; one RobotBackend implementation."""
from sim.camera import CameraSpec, SimCamera, front_spec, overhead_spec
from sim.cloth import Cloth, ClothParams
from sim.coverage import CoverageConfig, camera_coverage, covered_area_m2, mesh_coverage
from sim.errors import BusyError, ClothUnstable, SimError, UnknownName
from sim.garments import GarmentMesh, TowelSpec, TShirtSpec, default_spec, make_mesh
from sim.world import ClothState, GraspResult, PybulletWorld, WorldConfig, stability_problem

__all__ = [
    "BusyError", "CameraSpec", "Cloth", "ClothParams", "ClothState", "ClothUnstable", "CoverageConfig",
    "GarmentMesh", "GraspResult", "PybulletWorld", "SimCamera", "SimError", "TShirtSpec", "TowelSpec",
    "UnknownName", "WorldConfig", "camera_coverage", "covered_area_m2", "default_spec", "front_spec",
    "make_mesh", "mesh_coverage", "overhead_spec", "stability_problem",
]
