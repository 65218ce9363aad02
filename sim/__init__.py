"""The pybullet dry-run world: dual Gen3, cloth soft bodies, cameras; one RobotBackend implementation.

    world = PybulletWorld(WorldConfig(garment=TShirtSpec()))     # or TowelSpec(width_m=..., ...)
    InitialStates().apply(world, "crumpled", seed=3)             # sim.states, cached on disk
    world.execute(trajectory); while world.step(): ...           # RobotBackend (skills.backend)
    world.close_gripper("left") -> GraspResult(arm, caught_cloth, n_cloth_nodes)
    world.capture("overhead") -> RGBDFrame; world.camera("front") -> PinholeCamera

Ground truth for tests and evaluation: ``cloth_nodes_m()``, ``flat_nodes_m()``, ``garment``
(mesh, triangles, ``keypoints`` name -> node index, ``flat_area_m2``), ``keypoint_positions_m()``,
``mesh_coverage()``, ``cloth_state()`` / ``set_cloth_state()``, ``set_joint_positions_rad()``.
Pixel index (i, j) of a rendered frame is centred at (u, v) = (i, j) of its ``PinholeCamera``.
"""
from sim.camera import CameraSpec, SimCamera, front_spec, overhead_spec
from sim.cloth import Cloth, ClothParams
from sim.coverage import CoverageConfig, camera_coverage, covered_area_m2, mesh_coverage
from sim.errors import BusyError, ClothUnstable, SimError, TrajectoryMismatch, UnknownName
from sim.garments import GarmentMesh, TowelSpec, TShirtSpec, default_spec, make_mesh
from sim.world import ClothState, GraspResult, PybulletWorld, WorldConfig, stability_problem

__all__ = [
    "BusyError", "CameraSpec", "Cloth", "ClothParams", "ClothState", "ClothUnstable", "CoverageConfig",
    "GarmentMesh", "GraspResult", "PybulletWorld", "SimCamera", "SimError", "TShirtSpec", "TowelSpec",
    "TrajectoryMismatch", "UnknownName", "WorldConfig", "camera_coverage", "covered_area_m2", "default_spec", "front_spec",
    "make_mesh", "mesh_coverage", "overhead_spec", "stability_problem",
]
