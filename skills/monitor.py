"""A motion monitor around any ``RobotBackend``: every control step is checked against the limits.

``MonitoredBackend`` satisfies ``skills.backend.RobotBackend`` itself and forwards everything else
(a ``PybulletWorld``'s ``cloth_nodes_m``, ``settle``, ``close``, ...) to the backend it wraps. After
each ``step()`` it reads the measured joints and checks

- joint positions against the model's lower/upper limits (``DualArm.q_lower_rad``/``q_upper_rad``,
  i.e. ``kinematics/gen3_robotiq.urdf``), plus ``MonitorConfig.position_tolerance_rad``;
- joint velocities and accelerations, finite differences of the measured positions over the
  backend's ``control_period_s``, against the planner's ``JointLimits`` times
  ``MonitorConfig.tolerance``. They are judged only across steps taken while the backend was
  executing or holding: the history restarts at every ``execute``/``hold``/``stop`` and at the
  first step after a gap (an idle step, or backend time that passed outside this wrapper), so a
  teleport between motions (``set_joint_positions_rad``) is not a velocity;
- with a ``kinematics.clearance.ClearanceChecker``, the smallest arm-arm / arm-table distance
  (``min_distance_m``) against ``MonitorConfig.min_clearance_m``.

Modes (``MonitorConfig.mode``): "enforce" stops the arms, opens both grippers, records the
violation and raises ``skills.errors.BackendFailure`` with the numbers (a skill leaf turns it into a
failed skill of category BACKEND); "record" keeps and counts violations and raises nothing; "off"
only forwards. ``violations`` holds what was found, ``steps_checked`` the steps looked at, and
``summary()`` a JSON-able digest including the peak velocity/acceleration ratios to the limits.

``limits`` defaults to ``JointLimits.gen3_urdf()``, the fastest the skills plan (their approach and
retreat; everything else runs at the planner's slower MoveIt limits). The monitor's own settings are
``monitor_config`` and ``monitor_limits``, so that a wrapped world's ``config`` still reads through.
An enforced stop does not latch: a skill leaf's way back to its start after the failure is a new,
planned motion and is monitored like any other.

Not thread-safe (like the ``ClearanceChecker`` it may be given).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kinematics.errors import ConfigError
from kinematics.trajectory import JointLimits
from skills.backend import ARMS
from skills.errors import BackendFailure

MODES = ("enforce", "record", "off")
KINDS = ("position", "velocity", "acceleration", "clearance")
_UNITS = {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s^2", "clearance": "m"}
_DOF = 7


@dataclass(frozen=True)
class MonitorConfig:
    mode: str = "enforce"
    # Allowed = tolerance x the planner's limit: finite differences of the measured joints in pybullet
    # peaked at 1.0000 x (velocity) and 1.0019 x (acceleration) the limits over a pick & place and a
    # fling; 10 % leaves room for tracking jolts those two runs did not show.
    tolerance: float = 1.1
    # Beyond the URDF's position limits by more than this is a violation (tracking overshoot at a
    # planned limit; the Gen3's own firmware limits are the hard stop).
    position_tolerance_rad: float = 0.01
    # Below the planner's margins (ClearanceConfig: 20 mm arm-arm, 5 mm arm-table, and its sampled
    # check trusts intervals whose motion bound is under 20 mm), so a planned motion never trips it:
    # only contact or overlap of the collision shapes is a violation.
    min_clearance_m: float = 0.0
    max_kept: int = 1000  # violations kept in ``violations`` (all are counted)

    def __post_init__(self):
        if self.mode not in MODES:
            raise ConfigError(f"MonitorConfig.mode must be one of {MODES}, got {self.mode!r}")
        if not (np.isfinite(self.tolerance) and self.tolerance >= 1.0):
            raise ConfigError(f"MonitorConfig.tolerance must be finite and >= 1, got {self.tolerance}")
        if not (np.isfinite(self.position_tolerance_rad) and self.position_tolerance_rad >= 0):
            raise ConfigError(f"MonitorConfig.position_tolerance_rad must be finite and >= 0, "
                              f"got {self.position_tolerance_rad}")
        if not np.isfinite(self.min_clearance_m):
            raise ConfigError(f"MonitorConfig.min_clearance_m must be finite, got {self.min_clearance_m}")
        if self.max_kept < 0:
            raise ConfigError(f"MonitorConfig.max_kept must be >= 0, got {self.max_kept}")


@dataclass(frozen=True)
class MonitorViolation:
    """One limit crossed at one control step.

    ``joint`` is 1..7 (the URDF's joint_1..joint_7; 0 for clearance). ``value`` is what was measured
    (rad, rad/s, rad/s^2 or m, signed), ``limit`` the nominal limit (the bound crossed for a
    position, the planner's limit for velocity/acceleration, ``min_clearance_m``) and ``threshold``
    what was actually allowed (the limit with the monitor's tolerance). For clearance ``arm`` is
    the arm whose shape is too close to the table, or "both" for arm-arm, and ``pair`` names the
    two shapes.
    """

    time_s: float
    kind: str
    arm: str
    joint: int
    value: float
    limit: float
    threshold: float
    pair: tuple[str, str] = ()

    def describe(self) -> str:
        unit = _UNITS[self.kind]
        if self.kind == "clearance":
            what = " and ".join(self.pair) if self.pair else f"{self.arm} arm"
            return (f"clearance: {what} {self.value * 1000:.1f} mm apart at t = {self.time_s:.2f} s "
                    f"(need {self.limit * 1000:.1f} mm)")
        allowed = "" if self.threshold == self.limit else f", allowed {self.threshold:.3f}"
        return (f"{self.kind}: {self.arm} arm joint_{self.joint} at {self.value:.3f} {unit} "
                f"(limit {self.limit:.3f} {unit}{allowed}) at t = {self.time_s:.2f} s")


@dataclass
class _Peak:
    ratio: float = 0.0
    arm: str = ""
    joint: int = 0
    time_s: float = 0.0

    def as_dict(self) -> dict:
        return {"ratio": self.ratio, "arm": self.arm, "joint": self.joint, "time_s": self.time_s}


@dataclass
class _History:
    positions: list = field(default_factory=list)  # up to the two previous measured vectors
    time_s: float = float("nan")  # backend clock at the last entry


class MonitoredBackend:
    """``backend`` with every step checked; see the module docstring."""

    def __init__(self, backend, dual_arm, limits: JointLimits | None = None, clearance=None,
                 config: MonitorConfig | None = None):
        self._inner = backend
        # Names of its own that no backend is likely to have: every other attribute (a world's
        # ``config``, ``dual_arm``, ...) must reach the wrapped backend.
        self.monitor_config = config or MonitorConfig()
        self.monitor_limits = limits or JointLimits.gen3_urdf()
        self._clearance = clearance
        self._lower = np.asarray(dual_arm.q_lower_rad, dtype=float)
        self._upper = np.asarray(dual_arm.q_upper_rad, dtype=float)
        vel, acc, _ = self.monitor_limits.as_arrays14()
        self._vel, self._acc = np.asarray(vel, dtype=float), np.asarray(acc, dtype=float)
        self.violations: list[MonitorViolation] = []
        self.violation_counts: dict[str, int] = {k: 0 for k in KINDS}
        self.steps_checked = 0
        self._history = _History()
        self._peaks = {"velocity": _Peak(), "acceleration": _Peak()}
        self.min_clearance_seen_m = float("inf")
        self.min_position_margin_rad = float("inf")

    # ---- forwarding ------------------------------------------------------------------------------
    def __getattr__(self, name):
        # Only called for names this class does not define: hand them to the wrapped backend.
        inner = self.__dict__.get("_inner")
        if inner is None or name.startswith("__"):
            raise AttributeError(name)
        return getattr(inner, name)

    @property
    def wrapped(self):
        return self._inner

    @property
    def control_period_s(self) -> float:
        return self._inner.control_period_s

    @property
    def busy(self) -> bool:
        return self._inner.busy

    def joint_positions_rad(self) -> np.ndarray:
        return self._inner.joint_positions_rad()

    def close_gripper(self, arm: str):
        return self._inner.close_gripper(arm)

    def open_gripper(self, arm: str) -> None:
        self._inner.open_gripper(arm)

    def is_holding(self, arm: str) -> bool:
        return self._inner.is_holding(arm)

    def capture(self, camera: str = "overhead"):
        return self._inner.capture(camera)

    def camera(self, name: str = "overhead"):
        return self._inner.camera(name)

    def time_s(self) -> float:
        return self._inner.time_s()

    # ---- activities: each one restarts the finite-difference history ------------------------------
    def execute(self, trajectory) -> None:
        self._reset_history()
        self._inner.execute(trajectory)
        self._seed_history()

    def hold(self, duration_s: float, until_settled: bool = True) -> None:
        self._reset_history()
        self._inner.hold(duration_s, until_settled)
        self._seed_history()

    def stop(self) -> None:
        self._reset_history()
        self._inner.stop()

    def step(self) -> bool:
        if self.monitor_config.mode == "off":
            return self._inner.step()
        judged = bool(self._inner.busy)  # executing or holding: this step's motion is judged
        if self._history.positions and not abs(float(self._inner.time_s()) - self._history.time_s) <= 1e-9:
            self._reset_history()  # backend time passed outside this wrapper: no usable history
        try:
            running = self._inner.step()
        except BaseException:
            self._reset_history()
            raise
        q = np.asarray(self._inner.joint_positions_rad(), dtype=float).copy()
        t = float(self._inner.time_s())
        found = self._check(q, t, judged)
        self.steps_checked += 1
        if judged:
            h = self._history
            h.positions = (h.positions + [q])[-2:]
            h.time_s = t
        else:
            self._reset_history()
        if found:
            self._record(found)
            if self.monitor_config.mode == "enforce":
                self._halt(found)
        return running

    # ---- the checks ------------------------------------------------------------------------------
    def _check(self, q: np.ndarray, t: float, judged: bool) -> list[MonitorViolation]:
        found: list[MonitorViolation] = []
        tol = self.monitor_config.position_tolerance_rad
        finite = np.isfinite(q)
        margin = np.minimum(q - self._lower, self._upper - q)
        if finite.all():
            self.min_position_margin_rad = min(self.min_position_margin_rad, float(margin.min()))
        for i in np.flatnonzero(~finite | (margin < -tol)):
            if finite[i] and q[i] > self._upper[i]:
                found.append(self._violation(t, "position", i, q[i], self._upper[i], self._upper[i] + tol))
            else:  # below the lower limit, or not a number at all
                found.append(self._violation(t, "position", i, q[i], self._lower[i], self._lower[i] - tol))
        h = self._history.positions
        dt = float(self._inner.control_period_s)
        if judged and h and finite.all() and dt > 0:
            v = (q - h[-1]) / dt
            found += self._against(t, "velocity", v, self._vel)
            if len(h) == 2:
                a = (q - 2.0 * h[-1] + h[-2]) / (dt * dt)
                found += self._against(t, "acceleration", a, self._acc)
        if self._clearance is not None and finite.all():
            d = float(self._clearance.min_distance_m(q))
            self.min_clearance_seen_m = min(self.min_clearance_seen_m, d)
            if not d >= self.monitor_config.min_clearance_m:
                pair = self._closest_pair(q)
                arm = "both" if all(any(s.startswith(f"{a}_") for s in pair) for a in ARMS) else \
                    next((a for a in ARMS if any(s.startswith(f"{a}_") for s in pair)), "")
                found.append(MonitorViolation(t, "clearance", arm, 0, d, self.monitor_config.min_clearance_m,
                                              self.monitor_config.min_clearance_m, pair))
        return found

    def _against(self, t: float, kind: str, x: np.ndarray, limit: np.ndarray) -> list[MonitorViolation]:
        ratio = np.abs(x) / limit
        k = int(np.argmax(ratio))
        peak = self._peaks[kind]
        if ratio[k] > peak.ratio:
            arm, joint = self._arm_joint(k)
            peak.ratio, peak.arm, peak.joint, peak.time_s = float(ratio[k]), arm, joint, t
        thr = limit * self.monitor_config.tolerance
        return [self._violation(t, kind, i, x[i], limit[i], thr[i]) for i in np.flatnonzero(np.abs(x) > thr)]

    def _violation(self, t, kind, i, value, limit, threshold) -> MonitorViolation:
        arm, joint = self._arm_joint(int(i))
        return MonitorViolation(t, kind, arm, joint, float(value), float(limit), float(threshold))

    @staticmethod
    def _arm_joint(i: int) -> tuple[str, int]:
        return ARMS[i // _DOF], i % _DOF + 1

    def _closest_pair(self, q: np.ndarray) -> tuple[str, str]:
        names = getattr(self._clearance, "pair_names", None)
        if names is None or not hasattr(self._clearance, "distances_m"):
            return ()
        return tuple(names[int(np.argmin(self._clearance.distances_m(q)))])

    # ---- bookkeeping -----------------------------------------------------------------------------
    def _reset_history(self) -> None:
        self._history = _History()

    def _seed_history(self) -> None:
        # execute/hold start from where the arms are: the first step's velocity is judged from here.
        if self.monitor_config.mode == "off":
            return
        self._history = _History([np.asarray(self._inner.joint_positions_rad(), dtype=float).copy()],
                                 float(self._inner.time_s()))

    def _record(self, found: list[MonitorViolation]) -> None:
        for v in found:
            self.violation_counts[v.kind] += 1
        room = self.monitor_config.max_kept - len(self.violations)
        self.violations.extend(found[:max(room, 0)])

    def _halt(self, found: list[MonitorViolation]) -> None:
        # Position first, then velocity, acceleration, clearance; within a kind the largest excess.
        def order(v):
            excess = v.value / v.threshold if v.kind != "clearance" and v.threshold else 0.0
            return KINDS.index(v.kind), -abs(excess) if np.isfinite(excess) else -np.inf
        ranked = sorted(found, key=order)
        shown = "; ".join(v.describe() for v in ranked[:3])
        more = f"; and {len(ranked) - 3} more in the same step" if len(ranked) > 3 else ""
        try:
            self.stop()
        finally:
            for arm in ARMS:
                try:
                    self._inner.open_gripper(arm)
                except Exception:  # noqa: BLE001 - the failure below is what must be reported
                    pass
        raise BackendFailure(f"motion monitor stopped both arms and opened the grippers: {shown}{more}")

    @property
    def n_violations(self) -> int:
        return sum(self.violation_counts.values())

    def summary(self) -> dict:
        """JSON-able digest: mode, steps checked, violations by kind, the first few, and the peaks
        (largest |velocity| and |acceleration| as a ratio to the limits, closest clearance, smallest
        margin to a position limit)."""
        def finite_or_none(x):
            return float(x) if np.isfinite(x) else None
        return {
            "mode": self.monitor_config.mode, "tolerance": self.monitor_config.tolerance,
            "steps_checked": self.steps_checked,
            "violations": self.n_violations, "violations_by_kind": dict(self.violation_counts),
            "first_violations": [v.describe() for v in self.violations[:5]],
            "peak_velocity": self._peaks["velocity"].as_dict(),
            "peak_acceleration": self._peaks["acceleration"].as_dict(),
            "min_clearance_m": finite_or_none(self.min_clearance_seen_m),
            "min_position_margin_rad": finite_or_none(self.min_position_margin_rad),
        }
