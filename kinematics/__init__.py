"""Dual Kinova Gen3 kinematics: URDF, forward/inverse kinematics, Ruckig trajectories, clearance.

The bottom layer of FabricFold: it imports nothing from the other packages. Modules (import them
directly; this package does not re-export, so ``import kinematics.camera`` stays free of Pinocchio):

- ``gen3_robotiq.urdf``: one arm + 2F-85-like gripper. ``tool_frame`` is the pinch point, 0.120 m
  along ``end_effector_link`` z; its x axis is the fingers' closing direction; the pad tips reach
  5 mm beyond it. Finger joints: 0 = open (86 mm gap) .. 0.042 m each = closed (2 mm gap).
- ``dual_arm``: mounts, 14-vector slicing, limits, FK, ``grasp_rotation`` (paper's wrist constraint).
  Note: at Kinova's ``home`` pose the two tools of the default layout are only ~5 cm apart;
  ``q_retract_rad`` is the safe rest pose.
- ``dls``: ``DlsIK``, damped-least-squares IK (``ik.IKSolver``).
- ``trajectory``: ``JointLimits``, ``JointTrajectory``, ``TrajectoryPlanner`` (Ruckig).
- ``clearance``: ``ClearanceChecker`` (arm-arm, arm-table; Pinocchio + coal); ``dual_model`` builds
  the two-arm Pinocchio model it uses.
- ``spline``: the C2 cubic path used for Cartesian lines.
"""
