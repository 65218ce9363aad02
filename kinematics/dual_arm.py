"""Two Gen3 arms on either side of the table: mounts, joint vectors, forward kinematics, grasp rotations.

Both arms load the same single-arm URDF (``gen3_robotiq.urdf``); each arm's base pose in the world is
a mount (position + yaw about world z). Pinocchio sees a 7-DoF arm: the gripper's finger joints are
locked open with ``pin.buildReducedModel`` because fingers never move during arm planning.

Joint vectors are 14 long, left arm first (``arm_slice``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from kinematics.errors import ConfigError
from kinematics.pose import Pose, rot_x, rot_y, rot_z

ARMS = ("left", "right")
ARM_DOF = 7
FINGER_JOINTS = ("left_finger_joint", "right_finger_joint")
TOOL_FRAME = "tool_frame"
END_EFFECTOR_FRAME = "end_effector_link"
# Kinova's named poses (kortex_description's home and retract), the same joint values for both arms.
HOME_Q_RAD = (0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57)
RETRACT_Q_RAD = (0.0, -0.35, 3.14, -2.54, 0.0, -0.87, 1.57)

_DEFAULT_URDF = Path(__file__).resolve().parent / "gen3_robotiq.urdf"


@dataclass(frozen=True)
class ArmMount:
    """Where one arm's ``base_link`` sits: position (m, world) and yaw about world z (rad)."""

    name: str
    base_position_m: tuple[float, float, float]
    base_yaw_rad: float = 0.0

    def __post_init__(self):
        if self.name not in ARMS:
            raise ConfigError(f"arm mount name must be one of {ARMS}, got {self.name!r}")
        pos = np.asarray(self.base_position_m, dtype=float)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ConfigError(f"{self.name} base_position_m must be 3 finite numbers, got {self.base_position_m}")
        if not np.isfinite(self.base_yaw_rad):
            raise ConfigError(f"{self.name} base_yaw_rad must be finite, got {self.base_yaw_rad}")
        object.__setattr__(self, "base_position_m", tuple(float(v) for v in pos))
        object.__setattr__(self, "base_yaw_rad", float(self.base_yaw_rad))


@dataclass(frozen=True)
class DualArmConfig:
    """Layout of the two arms. Defaults: bases 1.2 m apart facing each other across the cloth
    workspace centred on the world origin, on the table-top plane z = 0."""

    left: ArmMount = field(default_factory=lambda: ArmMount("left", (-0.60, 0.0, 0.0), 0.0))
    right: ArmMount = field(default_factory=lambda: ArmMount("right", (0.60, 0.0, 0.0), np.pi))
    table_z_m: float = 0.0
    urdf_path: Path = _DEFAULT_URDF
    home_q_rad: tuple[float, ...] = HOME_Q_RAD

    def __post_init__(self):
        if self.left.name != "left" or self.right.name != "right":
            raise ConfigError(f"DualArmConfig needs mounts named 'left' and 'right', got "
                              f"{self.left.name!r} and {self.right.name!r}")
        if not Path(self.urdf_path).is_file():
            raise ConfigError(f"URDF not found: {self.urdf_path}")
        if len(self.home_q_rad) != ARM_DOF or not np.all(np.isfinite(self.home_q_rad)):
            raise ConfigError(f"home_q_rad must be {ARM_DOF} finite angles, got {self.home_q_rad}")
        if not np.isfinite(self.table_z_m):
            raise ConfigError(f"table_z_m must be finite, got {self.table_z_m}")


class DualArm:
    """Kinematic description of the dual-arm cell.

    ``model`` is the 7-DoF Pinocchio model of one arm (fingers locked open) in its own base frame;
    both arms share it and differ only by their base pose. ``fk`` keeps a private ``pin.Data``, so
    one ``DualArm`` must not be used from several threads at once; solvers create their own data
    with ``new_data()``.
    """

    ARMS = ARMS

    def __init__(self, config: DualArmConfig | None = None):
        self.config = config or DualArmConfig()
        self.urdf_path = Path(self.config.urdf_path)
        full = pin.buildModelFromUrdf(str(self.urdf_path))
        self._full_model = full
        missing = [j for j in FINGER_JOINTS if not full.existJointName(j)]
        if missing:
            raise ConfigError(f"URDF {self.urdf_path} lacks finger joints {missing}")
        self._locked_joint_ids = [full.getJointId(j) for j in FINGER_JOINTS]
        self.model = pin.buildReducedModel(full, self._locked_joint_ids, pin.neutral(full))
        if self.model.nq != ARM_DOF or self.model.nv != ARM_DOF:
            raise ConfigError(f"arm model must have nq = nv = {ARM_DOF} after locking the fingers, "
                              f"got nq={self.model.nq}, nv={self.model.nv} (continuous joints in the URDF?)")
        for frame in (TOOL_FRAME, END_EFFECTOR_FRAME):
            if not self.model.existFrame(frame):
                raise ConfigError(f"URDF {self.urdf_path} lacks frame {frame!r}")
        self.tool_frame_id = self.model.getFrameId(TOOL_FRAME)
        self._data = self.model.createData()

        lower7 = np.array(self.model.lowerPositionLimit, dtype=float)
        upper7 = np.array(self.model.upperPositionLimit, dtype=float)
        vel7 = np.array(self.model.velocityLimit, dtype=float)
        self.q_lower_rad = np.concatenate([lower7, lower7])
        self.q_upper_rad = np.concatenate([upper7, upper7])
        self.velocity_limit_rad_s = np.concatenate([vel7, vel7])
        home7 = np.asarray(self.config.home_q_rad, dtype=float)
        self.q_home_rad = np.concatenate([home7, home7])
        self.q_retract_rad = np.concatenate([np.asarray(RETRACT_Q_RAD)] * 2)
        for a in (self.q_lower_rad, self.q_upper_rad, self.velocity_limit_rad_s, self.q_home_rad,
                  self.q_retract_rad):
            a.setflags(write=False)
        if np.any(home7 < lower7) or np.any(home7 > upper7):
            raise ConfigError(f"home_q_rad {home7} is outside the joint limits")

        self._mounts = {"left": self.config.left, "right": self.config.right}
        self._world_from_base = {
            arm: pin.SE3(rot_z(m.base_yaw_rad), np.asarray(m.base_position_m, dtype=float))
            for arm, m in self._mounts.items()
        }

    # ---- naming and slicing -------------------------------------------------------------
    def check_arm(self, arm: str) -> str:
        if arm not in ARMS:
            raise ConfigError(f"unknown arm {arm!r}; arms are {ARMS}")
        return arm

    def arm_slice(self, arm: str) -> slice:
        """Where ``arm``'s joints sit in a 14-vector: left 0:7, right 7:14."""
        return slice(0, ARM_DOF) if self.check_arm(arm) == "left" else slice(ARM_DOF, 2 * ARM_DOF)

    def lower_rad(self, arm: str) -> np.ndarray:
        return self.q_lower_rad[self.arm_slice(arm)]

    def upper_rad(self, arm: str) -> np.ndarray:
        return self.q_upper_rad[self.arm_slice(arm)]

    def new_data(self) -> pin.Data:
        return self.model.createData()

    def frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            names = sorted({f.name for f in self.model.frames})
            raise ConfigError(f"unknown frame {name!r}; frames are {names}")
        return self.model.getFrameId(name)

    # ---- poses --------------------------------------------------------------------------
    def base_pose(self, arm: str) -> Pose:
        """World pose of ``arm``'s ``base_link``."""
        m = self._world_from_base[self.check_arm(arm)]
        return Pose(m.translation.copy(), m.rotation.copy())

    def world_from_base_se3(self, arm: str) -> pin.SE3:
        return self._world_from_base[self.check_arm(arm)].copy()

    def check_q7(self, q7, what: str = "q7") -> np.ndarray:
        q = np.asarray(q7, dtype=float)
        if q.shape != (ARM_DOF,):
            raise ConfigError(f"{what} must have shape ({ARM_DOF},), got {q.shape}")
        if not np.isfinite(q).all():
            raise ConfigError(f"{what} must be finite, got {q}")
        return q

    def check_q14(self, q14, what: str = "q14") -> np.ndarray:
        q = np.asarray(q14, dtype=float)
        if q.shape != (2 * ARM_DOF,):
            raise ConfigError(f"{what} must have shape ({2 * ARM_DOF},), got {q.shape}")
        if not np.isfinite(q).all():
            raise ConfigError(f"{what} must be finite, got {q}")
        return q

    def fk_base(self, q7, frame: str = TOOL_FRAME) -> pin.SE3:
        """Pose of ``frame`` in the arm's own base frame (SE3)."""
        q = self.check_q7(q7)
        fid = self.tool_frame_id if frame == TOOL_FRAME else self.frame_id(frame)
        pin.forwardKinematics(self.model, self._data, q)
        return pin.updateFramePlacement(self.model, self._data, fid).copy()

    def fk(self, arm: str, q7, frame: str = TOOL_FRAME) -> Pose:
        """World pose of ``frame`` (default ``tool_frame``, the pinch point) for ``arm`` at ``q7``."""
        m = self._world_from_base[self.check_arm(arm)] * self.fk_base(q7, frame)
        return Pose(m.translation, m.rotation)

    def tool_positions_m(self, arm: str, q7s) -> np.ndarray:
        """World tool_frame positions (K, 3) for a batch of configurations (K, 7); no Pose objects,
        for dense path checks."""
        qs = np.asarray(q7s, dtype=float)
        if qs.ndim != 2 or qs.shape[1] != ARM_DOF or not np.all(np.isfinite(qs)):
            raise ConfigError(f"q7s must be a finite (K, {ARM_DOF}) array, got shape {qs.shape}")
        wb = self._world_from_base[self.check_arm(arm)]
        out = np.empty((qs.shape[0], 3))
        for k, q in enumerate(qs):
            pin.forwardKinematics(self.model, self._data, q)
            out[k] = pin.updateFramePlacement(self.model, self._data, self.tool_frame_id).translation
        return out @ wb.rotation.T + wb.translation

    def fk_frames(self, arm: str, q7, frames=None) -> dict[str, Pose]:
        """World poses of several frames at once (default: every link frame plus ``tool_frame``)."""
        q = self.check_q7(q7)
        wb = self._world_from_base[self.check_arm(arm)]
        pin.framesForwardKinematics(self.model, self._data, q)
        if frames is None:
            frames = [f.name for f in self.model.frames if f.type == pin.FrameType.BODY]
        out = {}
        for name in frames:
            m = wb * self._data.oMf[self.frame_id(name)]
            out[name] = Pose(m.translation.copy(), m.rotation.copy())
        return out

    def fk14(self, q14) -> dict[str, Pose]:
        """Tool poses of both arms from a 14-vector."""
        q = self.check_q14(q14)
        return {arm: self.fk(arm, q[self.arm_slice(arm)]) for arm in ARMS}

    # ---- grasp orientation --------------------------------------------------------------
    def default_wrist_yaw_rad(self, arm: str) -> float:
        """The paper's wrist constraint: left +90 deg, right -90 deg about the base z axis."""
        return np.pi / 2 if self.check_arm(arm) == "left" else -np.pi / 2

    def grasp_rotation(self, arm: str, phi_rad: float = 0.0, yaw_rad: float | None = None) -> np.ndarray:
        """World rotation (3, 3) of ``tool_frame`` for a top-down grasp by ``arm``.

        Convention, all rotations about axes of the arm's BASE frame (extrinsic), applied in order:

        1. ``R_down = rot_x(pi)``: tool z points straight down (-z_base), tool x = +x_base
           (tool x is the fingers' closing direction), tool y = -y_base.
        2. wrist yaw ``rot_z(yaw)`` about base z: ``yaw_rad`` if given, else the paper's constraint
           +pi/2 for the left arm, -pi/2 for the right. Tool x (closing direction) is then +y_base for
           the left arm and -y_base for the right, i.e. world +y for both in the default layout.
        3. ``rot_y(phi)`` about base y: phi tilts the tool axis in the base x-z plane; with phi > 0 the
           tool z turns from straight down toward -x_base (the fingertips point back toward the base,
           the gripper body leans away from it).

        So ``R_world = R_world_from_base @ rot_y(phi) @ rot_z(yaw) @ rot_x(pi)``.
        With the default layout (bases yawed 0 and pi) the two arms' default grasp rotations are the
        same world rotation: +90 deg in the left base and -90 deg in the right base both point tool x
        along world +y.
        """
        if not np.isfinite(phi_rad):
            raise ConfigError(f"phi_rad must be finite, got {phi_rad}")
        yaw = self.default_wrist_yaw_rad(arm) if yaw_rad is None else float(yaw_rad)
        if not np.isfinite(yaw):
            raise ConfigError(f"yaw_rad must be finite, got {yaw_rad}")
        r_base = rot_y(float(phi_rad)) @ rot_z(yaw) @ rot_x(np.pi)
        return self._world_from_base[arm].rotation @ r_base

    def grasp_pose(self, arm: str, position_m, phi_rad: float = 0.0, yaw_rad: float | None = None) -> Pose:
        """Tool pose at ``position_m`` (world) with ``grasp_rotation``."""
        return Pose(position_m, self.grasp_rotation(arm, phi_rad, yaw_rad))
