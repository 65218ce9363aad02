"""Damped-least-squares inverse kinematics for one Gen3 arm (Pinocchio).

Each iteration: error ``e = log6(T_tool^-1 T_target)`` (a twist in the tool's LOCAL frame), the LOCAL
frame Jacobian ``J``, step ``dq = J^T (J J^T + lambda^2 I)^-1 e`` (damping keeps steps bounded near
singularities), step clipped to ``max_step_rad``, ``q`` clipped to the joint limits. The first attempt
starts from ``q_init_rad`` (warm start) or from the arm's home posture; further attempts start from
seeded random configurations. A target the arm cannot reach yields ``success=False`` with a reason:
Pinocchio is only ever given finite, correctly shaped inputs, so it does not raise.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from kinematics.dual_arm import DualArm
from kinematics.errors import ConfigError
from kinematics.ik import IKResult
from kinematics.pose import Pose

_TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class DlsConfig:
    position_tolerance_m: float = 1e-3
    orientation_tolerance_rad: float = 0.01
    damping: float = 1e-3  # lambda; lambda^2 is added to J J^T
    max_step_rad: float = 0.5  # per-joint cap on one iteration's step
    max_iterations: int = 60  # per attempt
    # An attempt whose error has not halved within this many iterations is abandoned for a restart:
    # DLS either converges quickly or sits against a limit/singularity.
    stall_iterations: int = 12
    random_restarts: int = 10  # more than reachable targets need (benchmarks.kinematics); a failure costs ~10 ms
    seed: int = 0
    # Targets farther than this from the shoulder (joint 2) are rejected without iterating; the
    # chain is ~1.02 m from joint 2 to the tool when stretched, the margin covers link offsets.
    reach_margin_m: float = 0.03

    def __post_init__(self):
        for name in ("position_tolerance_m", "orientation_tolerance_rad", "max_step_rad"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"DlsConfig.{name} must be finite and > 0, got {v}")
        if not (np.isfinite(self.damping) and self.damping >= 0):
            raise ConfigError(f"DlsConfig.damping must be finite and >= 0, got {self.damping}")
        for name in ("max_iterations", "stall_iterations"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"DlsConfig.{name} must be >= 1, got {getattr(self, name)}")
        if int(self.random_restarts) < 0:
            raise ConfigError(f"DlsConfig.random_restarts must be >= 0, got {self.random_restarts}")
        if not (np.isfinite(self.reach_margin_m) and self.reach_margin_m >= 0):
            raise ConfigError(f"DlsConfig.reach_margin_m must be finite and >= 0, got {self.reach_margin_m}")


class DlsIK:
    """``kinematics.ik.IKSolver`` by damped least squares. Not thread-safe (owns one ``pin.Data``).

    Restart seeds come from ``numpy.random.default_rng(config.seed)`` created afresh for each solve,
    so a given (arm, target, q_init) always gives the same answer, whatever was solved before.
    """

    def __init__(self, dual_arm: DualArm, config: DlsConfig | None = None):
        self.dual_arm = dual_arm
        self.config = config or DlsConfig()
        self._model = dual_arm.model
        self._data = dual_arm.new_data()
        self._fid = dual_arm.tool_frame_id
        self._lower = np.array(self._model.lowerPositionLimit, dtype=float)
        self._upper = np.array(self._model.upperPositionLimit, dtype=float)
        # Joints with a full turn of travel: restarts sample them in [-pi, pi) (anything else is the
        # same pose) and solutions are shifted by whole turns toward the start configuration.
        self._wraps = (self._upper - self._lower) >= _TWO_PI - 1e-9
        self._sample_lo = np.where(self._wraps, -np.pi, self._lower)
        self._sample_hi = np.where(self._wraps, np.pi, self._upper)
        self._damp_eye = (self.config.damping ** 2) * np.eye(6)
        self._base_inv = {arm: dual_arm.world_from_base_se3(arm).inverse() for arm in dual_arm.ARMS}
        shoulder_id = self._model.getJointId("joint_2")
        zero = pin.neutral(self._model)
        pin.forwardKinematics(self._model, self._data, zero)
        self._shoulder_base_m = self._data.oMi[shoulder_id].translation.copy()
        tool0 = pin.updateFramePlacement(self._model, self._data, self._fid).translation
        self._max_reach_m = float(np.linalg.norm(tool0 - self._shoulder_base_m)) + self.config.reach_margin_m

    # ------------------------------------------------------------------------------------------
    def solve(self, arm: str, target: Pose, q_init_rad: np.ndarray | None = None) -> IKResult:
        self.dual_arm.check_arm(arm)
        if not isinstance(target, Pose):
            raise ConfigError(f"IK target must be a kinematics.pose.Pose, got {type(target).__name__}")
        if q_init_rad is None:
            q_start = np.asarray(self.dual_arm.q_home_rad[self.dual_arm.arm_slice(arm)], dtype=float)
        else:
            q_start = self.dual_arm.check_q7(q_init_rad, "q_init_rad")
            q_start = np.clip(q_start, self._lower, self._upper)
        target_base = self._base_inv[arm] * pin.SE3(target.rotation, target.position_m)

        reach = float(np.linalg.norm(target_base.translation - self._shoulder_base_m))
        if reach > self._max_reach_m:
            return IKResult(False, q_start.copy(), reach - self._max_reach_m + self.config.reach_margin_m,
                            float("nan"), 0,
                            f"out of reach: target is {reach:.3f} m from the {arm} shoulder, "
                            f"reach is {self._max_reach_m - self.config.reach_margin_m:.3f} m")

        rng = np.random.default_rng(self.config.seed)
        best = None  # (score, q, pos_err, rot_err)
        total_iters = 0
        for attempt in range(1 + self.config.random_restarts):
            q0 = q_start if attempt == 0 else rng.uniform(self._sample_lo, self._sample_hi)
            q, pos_err, rot_err, iters, converged = self._descend(q0, target_base)
            total_iters += iters
            if converged:
                q = self._unwrap_toward(q, q_start)
                return IKResult(True, q, pos_err, rot_err, total_iters)
            score = pos_err / self.config.position_tolerance_m + rot_err / self.config.orientation_tolerance_rad
            if best is None or score < best[0]:
                best = (score, q, pos_err, rot_err)
        _, q, pos_err, rot_err = best
        return IKResult(False, q, pos_err, rot_err, total_iters,
                        f"no convergence after {1 + self.config.random_restarts} attempts: best residual "
                        f"{pos_err * 1000:.1f} mm / {rot_err:.3f} rad (tolerance "
                        f"{self.config.position_tolerance_m * 1000:.1f} mm / "
                        f"{self.config.orientation_tolerance_rad:.3f} rad)")

    # ------------------------------------------------------------------------------------------
    def _descend(self, q0: np.ndarray, target_base: pin.SE3):
        """One DLS attempt. Returns (q, position error m, orientation error rad, iterations, converged)."""
        cfg = self.config
        model, data, fid = self._model, self._data, self._fid
        q = q0.copy()
        ref_score = None
        pos_err = rot_err = np.inf
        for it in range(1, cfg.max_iterations + 1):
            pin.computeJointJacobians(model, data, q)
            tool = pin.updateFramePlacement(model, data, fid)
            err = pin.log6(tool.actInv(target_base)).vector
            pos_err = float(np.linalg.norm(target_base.translation - tool.translation))
            rot_err = float(np.linalg.norm(err[3:]))  # |log3(R^T R_target)| = rotation angle
            if pos_err <= cfg.position_tolerance_m and rot_err <= cfg.orientation_tolerance_rad:
                return q, pos_err, rot_err, it - 1, True
            score = pos_err + 0.1 * rot_err
            if ref_score is None or score < 0.5 * ref_score:
                ref_score, ref_it = score, it
            elif it - ref_it >= cfg.stall_iterations:
                break
            jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
            dq = jac.T @ np.linalg.solve(jac @ jac.T + self._damp_eye, err)
            peak = float(np.max(np.abs(dq)))
            if peak > cfg.max_step_rad:
                dq *= cfg.max_step_rad / peak
            q = np.clip(q + dq, self._lower, self._upper)
        return q, pos_err, rot_err, it, False

    def _unwrap_toward(self, q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
        """Shift full-turn joints by multiples of 2 pi toward ``q_ref`` (same pose, shorter motion)."""
        out = q.copy()
        turns = np.round((q_ref - q) / _TWO_PI)
        shifted = q + turns * _TWO_PI
        ok = self._wraps & (shifted >= self._lower) & (shifted <= self._upper)
        out[ok] = shifted[ok]
        return out
