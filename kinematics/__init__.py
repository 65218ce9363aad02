"""Dual Kinova Gen3 kinematics: URDF, forward/inverse kinematics, Ruckig trajectories, clearance.

The bottom layer of FabricFold: it imports nothing from the other packages.
"""
