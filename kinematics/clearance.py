"""Arm-arm and arm-table clearance of configurations and planned trajectories (Pinocchio + coal).

Pairs checked: every left-arm collision shape against every right-arm shape (fingers included), and
every arm shape against the table (a slab whose top is the table plane) except each arm's
``base_link`` (mounted on it) and its finger pads (grasping touches the table). Self-collision within
one arm is not checked.

Trajectories are checked on samples, coarse first and refined only where needed: any point of an
arm moves at most ``sum_j lever_j |dq_j|`` between two samples (``levers_m``: per-joint bounds
computed from the model), so an interval whose end margins
``m_a, m_b`` and motion bound ``b`` give ``(m_a + m_b - b) / 2 >= 0`` cannot hide a violation (for
motions monotonic within the interval) and is not split; other intervals are halved until ``b`` is
below ``refine_tolerance_m``, then trusted. Bounds and margins are per group (arm-arm uses both arms'
motion, a table group only its own arm's).
"""
from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from kinematics.dual_arm import DualArm
from kinematics.dual_model import build_dual_collision_model
from kinematics.errors import ConfigError, TrajectoryRefused

_TABLE = "table"


@dataclass(frozen=True)
class ClearanceConfig:
    min_clearance_m: float = 0.02  # arm-arm
    min_table_clearance_m: float = 0.005  # arm-table (gripper body, wrist, ...), fingers excluded
    table_excluded_links: tuple[str, ...] = ("base_link", "left_finger_link", "right_finger_link")
    table_half_size_m: float = 2.0  # the table slab spans +-this in x and y around the world origin
    initial_interval_s: float = 0.25
    refine_tolerance_m: float = 0.02
    max_samples: int = 400

    def __post_init__(self):
        for name in ("min_clearance_m", "min_table_clearance_m"):
            if not np.isfinite(getattr(self, name)):
                raise ConfigError(f"ClearanceConfig.{name} must be finite, got {getattr(self, name)}")
        for name in ("table_half_size_m", "initial_interval_s", "refine_tolerance_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"ClearanceConfig.{name} must be finite and > 0, got {v}")
        if self.max_samples < 2:
            raise ConfigError(f"ClearanceConfig.max_samples must be >= 2, got {self.max_samples}")


@dataclass(frozen=True)
class ClearanceReport:
    """Closest approach found over a trajectory (or one configuration).

    ``min_distance_m``/``pair``/``worst_time_s`` describe the closest pair of all checked pairs;
    ``ok`` is False when any arm-arm distance fell below the arm-arm threshold or any arm-table
    distance below the table threshold (distances <= 0 are contact/penetration).
    """

    min_distance_m: float
    ok: bool
    worst_time_s: float
    pair: tuple[str, str]
    arm_arm_distance_m: float
    arm_table_distance_m: float
    samples: int
    reason: str = ""


class ClearanceChecker:
    """Not thread-safe (owns its ``pin.Data`` / ``pin.GeometryData``).

    Pairs are split into three groups with their own geometry model each: arm-arm, left-table,
    right-table. ``pin.computeDistances`` then returns each group's closest pair from C++, so a
    trajectory sample costs three group queries instead of reading back every pair in Python.
    """

    GROUPS = ("arm-arm", "left-table", "right-table")

    def __init__(self, dual_arm: DualArm, config: ClearanceConfig | None = None):
        self.dual_arm = dual_arm
        self.config = config or ClearanceConfig()
        model, geom = build_dual_collision_model(dual_arm)
        size = 2.0 * self.config.table_half_size_m
        slab_m = 0.1
        top = dual_arm.config.table_z_m
        geom.addGeometryObject(pin.GeometryObject(
            _TABLE, 0, 0, pin.SE3(np.eye(3), np.array([0.0, 0.0, top - slab_m / 2])), coal.Box(size, size, slab_m)))
        names = [self._link_name(o.name) for o in geom.geometryObjects]
        table_id = names.index(_TABLE)
        excluded = {f"{arm}_{link}" for arm in dual_arm.ARMS for link in self.config.table_excluded_links}
        pairs = {
            "arm-arm": [(i, k) for i, a in enumerate(names) for k, b in enumerate(names)
                        if a.startswith("left_") and b.startswith("right_")],
            "left-table": [(i, table_id) for i, a in enumerate(names) if a.startswith("left_") and a not in excluded],
            "right-table": [(i, table_id) for i, a in enumerate(names) if a.startswith("right_") and a not in excluded],
        }
        self._model = model
        self._data = model.createData()
        self._names = names
        self._groups = []
        for group in self.GROUPS:
            g = geom.copy()
            g.removeAllCollisionPairs()
            for i, k in pairs[group]:
                g.addCollisionPair(pin.CollisionPair(i, k))
            self._groups.append((g, pin.GeometryData(g), [(names[i], names[k]) for i, k in pairs[group]]))
        self._left = dual_arm.arm_slice("left")
        self._right = dual_arm.arm_slice("right")
        self.levers_m = self._joint_levers_m(model, geom)

    @staticmethod
    def _joint_levers_m(model: pin.Model, geom: pin.GeometryModel) -> np.ndarray:
        """Per joint, an upper bound on the distance from its origin to any collision shape it moves:
        the chain length down to the shape's joint plus the shape's extent (AABB radius). A rotation
        dq of that joint moves no shape point by more than lever * |dq|."""
        offsets = [float(np.linalg.norm(model.jointPlacements[i].translation)) for i in range(model.njoints)]
        levers = np.zeros(model.nv)
        for obj in geom.geometryObjects:
            if obj.parentJoint == 0:
                continue
            obj.geometry.computeLocalAABB()
            extent = (float(np.linalg.norm(obj.placement.translation)) + float(np.linalg.norm(obj.geometry.aabb_center))
                      + float(obj.geometry.aabb_radius))
            node, chain = obj.parentJoint, 0.0
            while node != 0:
                idx = model.joints[node].idx_v
                levers[idx] = max(levers[idx], chain + extent)
                chain += offsets[node]
                node = model.parents[node]
        return levers

    @staticmethod
    def _link_name(geometry_name: str) -> str:
        # Pinocchio names collision geometries "<link>_<index>"
        head, _, tail = geometry_name.rpartition("_")
        return head if tail.isdigit() and head else geometry_name

    @property
    def pair_names(self) -> list[tuple[str, str]]:
        """Every checked pair, group by group (arm-arm, left-table, right-table)."""
        return [p for _, _, names in self._groups for p in names]

    def _place(self, q14) -> np.ndarray:
        q = self.dual_arm.check_q14(q14)
        pin.forwardKinematics(self._model, self._data, q)
        return q

    def distances_m(self, q14) -> np.ndarray:
        """Distance (m) of every checked pair at ``q14``, in ``pair_names`` order (negative: overlap)."""
        self._place(q14)
        out = []
        for g, gd, _ in self._groups:
            pin.updateGeometryPlacements(self._model, self._data, g, gd)
            pin.computeDistances(g, gd)
            out += [r.min_distance for r in gd.distanceResults]
        return np.array(out)

    def _group_minima(self, q14):
        """(closest distance per group (3,), closest pair per group)."""
        self._place(q14)
        dists, pairs = np.empty(len(self._groups)), []
        for n, (g, gd, names) in enumerate(self._groups):
            pin.updateGeometryPlacements(self._model, self._data, g, gd)
            idx = pin.computeDistances(g, gd)
            dists[n] = gd.distanceResults[idx].min_distance
            pairs.append(names[idx])
        return dists, pairs

    def min_distance_m(self, q14) -> float:
        """Smallest arm-arm or arm-table distance at ``q14``."""
        return float(np.min(self._group_minima(q14)[0]))

    def check(self, trajectory, min_clearance_m: float | None = None,
              min_table_clearance_m: float | None = None) -> ClearanceReport:
        """Closest approach along ``trajectory`` (anything with ``duration_s`` and ``positions_at``).
        Refinement stops at the first violation found: a refused plan is not explored further."""
        cfg = self.config
        arm_thr = cfg.min_clearance_m if min_clearance_m is None else float(min_clearance_m)
        table_thr = cfg.min_table_clearance_m if min_table_clearance_m is None else float(min_table_clearance_m)
        if not (np.isfinite(arm_thr) and np.isfinite(table_thr)):
            raise ConfigError(f"clearance thresholds must be finite, got {arm_thr}, {table_thr}")
        duration = float(trajectory.duration_s)
        if not (np.isfinite(duration) and duration >= 0):
            raise ConfigError(f"trajectory duration must be finite and >= 0, got {duration}")
        thr = np.array([arm_thr, table_thr, table_thr])
        samples: dict[float, tuple] = {}
        violated = False

        def at(t: float):
            nonlocal violated
            if t not in samples:
                q = np.asarray(trajectory.positions_at(t), dtype=float)
                d, pairs = self._group_minima(q)
                samples[t] = (q, d, pairs)
                violated = violated or bool(np.any(d < thr))
            return samples[t]

        n0 = max(1, int(np.ceil(duration / cfg.initial_interval_s)))
        grid = np.linspace(0.0, duration, n0 + 1) if duration > 0 else np.array([0.0])
        boundaries = getattr(trajectory, "segment_times_s", ())
        grid = np.unique(np.concatenate([grid, np.clip(np.asarray(boundaries, dtype=float), 0.0, duration)]))
        for t in grid:
            at(float(t))
        stack = [(float(a), float(b)) for a, b in zip(grid[:-1], grid[1:])]
        while stack and not violated and len(samples) < cfg.max_samples:
            ta, tb = stack.pop()
            (qa, da, _), (qb, db, _) = at(ta), at(tb)
            moved = self.levers_m * np.abs(qb - qa)
            s_left, s_right = float(moved[self._left].sum()), float(moved[self._right].sum())
            bound = np.array([s_left + s_right, s_left, s_right])
            lower = (da + db - bound) / 2 - thr  # lowest margin the interval could hide, per group
            need = (lower < 0) & (bound > cfg.refine_tolerance_m)
            if np.any(need):
                tm = 0.5 * (ta + tb)
                stack += [(ta, tm), (tm, tb)]

        times = sorted(samples)
        dist = np.vstack([samples[t][1] for t in times])  # (samples, groups)
        k, g = np.unravel_index(int(np.argmin(dist)), dist.shape)
        margin = dist - thr
        ok = bool(np.all(margin >= 0))
        reason = ""
        if not ok:
            kk, gg = np.unravel_index(int(np.argmin(margin)), dist.shape)
            a, b = samples[times[kk]][2][gg]
            reason = (f"clearance: {a} and {b} are {dist[kk, gg] * 1000:.0f} mm apart at t = {times[kk]:.2f} s "
                      f"(need {thr[gg] * 1000:.0f} mm)")
        return ClearanceReport(
            min_distance_m=float(dist[k, g]), ok=ok, worst_time_s=float(times[k]), pair=samples[times[k]][2][g],
            arm_arm_distance_m=float(dist[:, 0].min()), arm_table_distance_m=float(dist[:, 1:].min()),
            samples=len(times), reason=reason)

    def require(self, trajectory, min_clearance_m: float | None = None,
                min_table_clearance_m: float | None = None) -> ClearanceReport:
        """``check``, raising ``TrajectoryRefused`` (with the offending pair) when it is not ok."""
        report = self.check(trajectory, min_clearance_m, min_table_clearance_m)
        if not report.ok:
            raise TrajectoryRefused(report.reason)
        return report
