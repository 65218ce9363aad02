"""The pybullet dry-run world: dual Gen3, cloth soft bodies, cameras; one RobotBackend implementation."""
