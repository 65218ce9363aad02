"""``PybulletWorld``: the dry-run ``RobotBackend`` (table, two Gen3 arms, one garment, cameras).

Time advances in control periods of ``substeps`` physics steps. Speed levers (each switchable in
``WorldConfig`` so their effect can be measured):

- ``skip_resting_physics``: while no cloth is grasped and the cloth is at rest, nothing in the
  world can move it (arms only touch cloth through grasp anchors), so control periods advance the
  clock and set the arm joints kinematically along the trajectory without physics steps (at its
  velocity; a motion that has run physics keeps running it to its end);
- settle detection: the cloth counts as at rest once its fastest node is below
  ``settle_speed_m_s`` for ``settle_periods`` control periods, or once nothing has touched it for
  ``untouched_rest_s`` (see ``WorldConfig``); ``hold(until_settled=True)`` ends then;
- self-collision off by default (``ClothParams.self_collision``; see ``default_cloth_params``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from kinematics.camera import PinholeCamera, RGBDFrame
from kinematics.dual_arm import ARMS, DualArm, DualArmConfig
from kinematics.errors import ConfigError
from sim.arms import FINGER_LINK, SimArms
from sim.camera import CameraSpec, SimCamera, front_spec, overhead_spec
from sim.cloth import Cloth, ClothParams
from sim.coverage import CoverageConfig, mesh_coverage
from sim.errors import BusyError, ClothUnstable, SimError, TrajectoryMismatch, UnknownName
from sim.garments import GarmentMesh, GarmentSpec, TowelSpec, TShirtSpec, make_mesh
from sim.pinch import pinched_nodes


def default_cloth_params(spec: GarmentSpec) -> ClothParams:
    """Neither garment self-collides by default: pybullet's self-contact moves a pile that also
    touches the table.

    Measured (``python -m benchmarks.sim --drift``, ``sim/drift.py``): a crumpled
    T-shirt with self-collision, untouched on the table, slid as one piece under raw physics -
    10 cached piles: median 10.3 cm in 2 s, 7 over 5 cm, one fell off, one exploded; in
    ``fold_tshirt`` the released shirt accelerated at ~2.5 m/s^2 across the table and fell off
    (seeds 0, 1, 2 all ended so). The same pile floating without gravity or table kept its centre
    of mass within 0.1 mm, and without self-collision it lay still: the push comes from Bullet's
    soft self-contact next to a rigid contact, which does not conserve momentum. Margins, repulsion,
    friction, physics rate and un-threading the layers did not remove it (see ``sim/drift.py``).
    Without self-collision a garment's layers can pass through each other (the grasp holds the
    layer its fingers meet, ``WorldConfig.grasp_layer_spread_m``), as the towel always has; a
    tucked sleeve still lies under the body's outline, but nothing stops it sliding out.
    ``ClothParams(self_collision=True)`` is still available (480 Hz; it explodes at 240 Hz).
    """
    return ClothParams()


@dataclass(frozen=True)
class WorldConfig:
    """Everything a world is built from. ``physics_hz=None`` picks 480 Hz for self-colliding cloth
    (it explodes at 240 Hz) and 240 Hz otherwise; ``cloth=None`` picks ``default_cloth_params``."""

    garment: GarmentSpec = field(default_factory=TowelSpec)
    cloth: ClothParams | None = None
    physics_hz: float | None = None
    control_period_s: float = 1.0 / 30.0
    arms: DualArmConfig = field(default_factory=DualArmConfig)
    cameras: tuple[CameraSpec, ...] = field(default_factory=lambda: (overhead_spec(), front_spec()))
    table_half_extent_m: tuple[float, float] = (1.0, 0.8)
    grasp_radius_m: float = 0.02
    min_grasp_nodes: int = 3
    # A gripper holds the layer its fingers meet: caught nodes lie within this distance of the
    # nearest one on the flat cloth (None: every layer inside the pinch region, which on the
    # towel, whose layers pass through each other, grabbed nodes up to 53 cm apart on the cloth).
    grasp_layer_spread_m: float | None = 0.06
    settle_speed_m_s: float = 0.03
    settle_periods: int = 3
    skip_resting_physics: bool = True
    # Self-colliding cloth only: nothing in the world moves a cloth that no gripper holds, so
    # once it has been left alone this long (since a release, a restored state or scripted proxy
    # steps) it counts as at rest even if its nodes still move. A crumpled T-shirt never gets below
    # settle_speed_m_s: layers threaded through each other (sim.tangles) keep its self-contact
    # jittering, and the untouched pile crawled across the table (fold_tshirt seed 0: 0.5 m in
    # 1.2 s during an approach, over the table's front edge). None: speed decides alone.
    # The towel (no self-contact) does come to rest, so it keeps the speed test only.
    untouched_rest_s: float | None = 2.0
    # Stacked layers landing on the table dent it for a few steps; deeper than this is a failure.
    max_sink_m: float = 0.05
    start_tolerance_rad: float = 0.02
    coverage: CoverageConfig = field(default_factory=CoverageConfig)
    gui: bool = False

    def __post_init__(self):
        if not isinstance(self.garment, (TowelSpec, TShirtSpec)):
            raise ConfigError(f"garment must be a TowelSpec or TShirtSpec, got {type(self.garment).__name__}")
        if self.physics_hz is not None and not 120 <= self.physics_hz <= 2000:
            raise ConfigError(f"physics_hz must be in [120, 2000] (coarser explodes), got {self.physics_hz}")
        if not 0 < self.control_period_s <= 0.2:
            raise ConfigError(f"control_period_s must be in (0, 0.2], got {self.control_period_s}")
        if self.grasp_layer_spread_m is not None and not self.grasp_layer_spread_m > 0:
            raise ConfigError(f"WorldConfig.grasp_layer_spread_m must be positive or None, got {self.grasp_layer_spread_m}")
        if self.untouched_rest_s is not None and not self.untouched_rest_s > 0:
            raise ConfigError(f"WorldConfig.untouched_rest_s must be positive or None, got {self.untouched_rest_s}")
        for n in ("grasp_radius_m", "settle_speed_m_s", "start_tolerance_rad"):
            if not getattr(self, n) > 0:
                raise ConfigError(f"WorldConfig.{n} must be positive, got {getattr(self, n)}")
        if self.min_grasp_nodes < 1 or self.settle_periods < 1:
            raise ConfigError("min_grasp_nodes and settle_periods must be >= 1")
        names = [c.name for c in self.cameras]
        if len(set(names)) != len(names):
            raise ConfigError(f"camera names must be unique, got {names}")

    @property
    def cloth_params(self) -> ClothParams:
        return self.cloth if self.cloth is not None else default_cloth_params(self.garment)

    @property
    def physics_rate_hz(self) -> float:
        if self.physics_hz is not None:
            return float(self.physics_hz)
        return 480.0 if self.cloth_params.self_collision else 240.0


@dataclass(frozen=True)
class GraspResult:
    """Same fields as ``skills.backend.GraspReport`` (sim does not import skills)."""

    arm: str
    caught_cloth: bool
    n_cloth_nodes: int = 0


@dataclass(frozen=True)
class ClothState:
    """A snapshot of every cloth node (m, world) for ``set_cloth_state``."""

    nodes_m: np.ndarray


@dataclass
class _Motion:
    trajectory: object
    start_s: float
    duration_s: float
    # set once a control period of this motion ran physics: the rest of it does too (see step)
    physics: bool = False


@dataclass
class _Hold:
    start_s: float
    duration_s: float
    until_settled: bool


class PybulletWorld:
    """The dry-run world. Implements ``skills.backend.RobotBackend`` structurally."""

    def __init__(self, config: WorldConfig | None = None, dual_arm: DualArm | None = None):
        self.config = config or WorldConfig()
        cfg = self.config
        self.dual_arm = dual_arm or DualArm(cfg.arms)
        self.physics_dt_s = 1.0 / cfg.physics_rate_hz
        self.substeps = max(1, round(cfg.control_period_s / self.physics_dt_s))
        self.control_period_s = self.substeps * self.physics_dt_s
        self.client = p.connect(p.GUI if cfg.gui else p.DIRECT)
        if self.client < 0:
            raise SimError("could not connect to pybullet")
        try:
            self._build()
        except Exception:
            p.disconnect(self.client)
            raise
        self._time_s = 0.0
        self._activity: _Motion | _Hold | None = None
        self._anchors: dict[str, list[int]] = {arm: [] for arm in ARMS}
        self._anchor_nodes: dict[str, list[int]] = {arm: [] for arm in ARMS}
        self._prev_nodes = self.cloth.nodes_m()
        self._slow_periods = 0
        self._settled = False
        self._touched_s = 0.0  # clock time the cloth was last held, released, placed or proxy-stepped
        self.n_physics_steps = 0

    def _build(self) -> None:
        c, cfg = self.client, self.config
        p.resetSimulation(p.RESET_USE_DEFORMABLE_WORLD, physicsClientId=c)
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setTimeStep(self.physics_dt_s, physicsClientId=c)
        hx, hy = cfg.table_half_extent_m
        top_z = cfg.arms.table_z_m
        # A thick slab: cloth nodes pushed down by stacked layers must not tunnel out of its underside.
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[hx, hy, 0.1], physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[hx, hy, 0.1], rgbaColor=[0.55, 0.5, 0.45, 1],
                                  physicsClientId=c)
        self.table_id = p.createMultiBody(0, col, vis, basePosition=[0, 0, top_z - 0.1], physicsClientId=c)
        p.changeDynamics(self.table_id, -1, lateralFriction=0.8, physicsClientId=c)
        self.arms = SimArms(c, self.dual_arm)
        self.mesh: GarmentMesh = make_mesh(cfg.garment)
        self.cloth = Cloth(c, self.mesh, cfg.cloth_params)
        # Flat on the table, a hair above it so the first contact is gentle.
        self._flat_nodes = self.mesh.vertices_m + np.array([0.0, 0.0, top_z + 0.002])
        self._flat_nodes.setflags(write=False)
        self.cloth.set_nodes_m(self._flat_nodes)
        self.cameras = {s.name: SimCamera(c, s) for s in cfg.cameras}

    # ---- RobotBackend ---------------------------------------------------------------------
    def joint_positions_rad(self) -> np.ndarray:
        return self.arms.positions_rad()

    @property
    def busy(self) -> bool:
        return self._activity is not None

    def time_s(self) -> float:
        return self._time_s

    def execute(self, trajectory) -> None:
        if self.busy:
            raise BusyError("execute() while an execute/hold is in progress; call stop() first")
        try:
            duration = float(trajectory.duration_s)
            q0 = np.asarray(trajectory.positions_at(0.0), dtype=float)
        except AttributeError as e:
            raise ConfigError(f"execute() needs duration_s and positions_at(t): {e}") from None
        if not math.isfinite(duration) or duration < 0:
            raise ConfigError(f"trajectory duration_s must be finite and >= 0, got {duration}")
        if q0.shape != (14,) or not np.all(np.isfinite(q0)):
            raise ConfigError(f"trajectory positions must be finite (14,), got shape {q0.shape}")
        err = np.max(np.abs(q0 - self.joint_positions_rad()))
        if err > self.config.start_tolerance_rad:
            raise TrajectoryMismatch(f"trajectory starts {err:.3f} rad away from the current joints "
                           f"(tolerance {self.config.start_tolerance_rad} rad)")
        self._activity = _Motion(trajectory, self._time_s, duration)

    def hold(self, duration_s: float, until_settled: bool = True) -> None:
        if self.busy:
            raise BusyError("hold() while an execute/hold is in progress; call stop() first")
        try:
            duration = float(duration_s)
        except (TypeError, ValueError):
            raise ConfigError(f"hold duration_s must be a number, got {duration_s!r}") from None
        if not math.isfinite(duration) or duration < 0:
            raise ConfigError(f"hold duration_s must be finite and >= 0, got {duration_s}")
        self._activity = _Hold(self._time_s, duration, bool(until_settled))

    def stop(self) -> None:
        self._activity = None
        self.arms.drive(self.arms.positions_rad())

    def step(self) -> bool:
        """One control period. Physics runs unless nothing is grasped and the cloth rests."""
        act = self._activity
        moving = isinstance(act, _Motion)
        # A motion that has run physics keeps it to its end: its joints track the trajectory a
        # little behind, and setting them onto it when the cloth comes to rest mid-motion is a
        # jump the real arm does not make. The motion monitor read it as an acceleration past the
        # limit (census seed 2013: 5.79 rad/s^2 against 4.94 in the retreat after its first
        # fling, docs/results/census-towel-crumpled; the cloth dropped 3 cm under a joint motion
        # in tests/sim/test_world.py: four, each 8.1).
        skip = (self.config.skip_resting_physics and self._settled and not self._holding_any()
                and not self.config.gui and not (moving and act.physics))
        if skip:
            self._time_s += self.control_period_s
            if moving:
                t = min(self._time_s - act.start_s, act.duration_s)
                q = np.asarray(act.trajectory.positions_at(t), dtype=float)
                q_next = np.asarray(act.trajectory.positions_at(min(t + self.physics_dt_s, act.duration_s)))
                # at the trajectory's velocity, so that physics taking over (the cloth touched)
                # starts the joints moving, not from rest
                self.arms.set_positions_rad(q, (q_next - q) / self.physics_dt_s)
        else:
            if moving:
                act.physics = True
            for _ in range(self.substeps):
                self._time_s += self.physics_dt_s
                if isinstance(act, _Motion):
                    t = min(self._time_s - act.start_s, act.duration_s)
                    q = np.asarray(act.trajectory.positions_at(t), dtype=float)
                    q_next = np.asarray(act.trajectory.positions_at(min(t + self.physics_dt_s, act.duration_s)))
                    self.arms.drive(q, (q_next - q) / self.physics_dt_s)
                p.stepSimulation(physicsClientId=self.client)
                self.n_physics_steps += 1
            self._update_settle()
        if act is not None and self._finished(act):
            if isinstance(act, _Motion):
                self.arms.drive(np.asarray(act.trajectory.positions_at(act.duration_s), dtype=float))
            self._activity = None
        return self.busy

    def _finished(self, act) -> bool:
        elapsed = self._time_s - act.start_s + 1e-9
        if isinstance(act, _Motion):
            return elapsed >= act.duration_s
        return elapsed >= act.duration_s or (act.until_settled and self._settled)

    def _update_settle(self) -> None:
        nodes = self.cloth.nodes_m()
        self._check_stable(nodes)
        speed = float(np.max(np.linalg.norm(nodes - self._prev_nodes, axis=1))) / self.control_period_s
        self._prev_nodes = nodes
        self._slow_periods = self._slow_periods + 1 if speed < self.config.settle_speed_m_s else 0
        self._settled = self._slow_periods >= self.config.settle_periods or self._left_alone()

    def _left_alone(self) -> bool:
        limit = self.config.untouched_rest_s
        if limit is None or not self.config.cloth_params.self_collision or self._holding_any():
            return False
        return self._time_s - self._touched_s >= limit - 1e-9

    def _touch(self) -> None:
        self._settled = False
        self._slow_periods = 0
        self._touched_s = self._time_s

    def _check_stable(self, nodes: np.ndarray) -> None:
        problem = stability_problem(nodes, self.config.table_half_extent_m, self.config.arms.table_z_m,
                                    self.config.max_sink_m)
        if problem:
            raise ClothUnstable(f"{self.mesh.kind} cloth at t={self._time_s:.2f} s: {problem}")

    @property
    def cloth_settled(self) -> bool:
        return self._settled

    def close_gripper(self, arm: str) -> GraspResult:
        """Close ``arm``'s fingers; anchor the cloth nodes in the pinch region to the finger link."""
        self.arms.check_arm(arm)
        if self._anchors[arm]:
            return GraspResult(arm, True, len(self._anchors[arm]))
        self.arms.set_fingers(arm, closed=True)
        inside = self.pinched_nodes_at(self.arms.link_position_m(arm))
        # A node already anchored to the other gripper stays there (one anchor per node).
        other = set().union(*(self._held_nodes(a) for a in ARMS if a != arm))
        inside = [int(i) for i in inside if int(i) not in other]
        if not inside:
            return GraspResult(arm, False, 0)
        body, link = self.arms.body[arm], self.arms.link_index(arm, FINGER_LINK)
        self._anchors[arm] = [p.createSoftBodyAnchor(self.cloth.body_id, i, body, link, physicsClientId=self.client)
                              for i in inside]
        self._anchor_nodes[arm] = inside
        self._touch()
        return GraspResult(arm, True, len(inside))

    def pinched_nodes_at(self, pinch_m) -> list[int]:
        """Cloth nodes fingers closing at ``pinch_m`` would catch now (``sim.pinch.pinched_nodes``
        with this world's grasp radius and layer rule), ignoring what a gripper already holds."""
        return pinched_nodes(self.cloth.nodes_m(), self.mesh.triangles, np.asarray(pinch_m, dtype=float),
                             self.config.grasp_radius_m, self.config.min_grasp_nodes, rest_nodes_m=self._flat_nodes,
                             max_rest_spread_m=self.config.grasp_layer_spread_m)

    def _held_nodes(self, arm: str) -> set[int]:
        return set(self._anchor_nodes[arm])

    def open_gripper(self, arm: str) -> None:
        self.arms.check_arm(arm)
        for cid in self._anchors[arm]:
            p.removeConstraint(cid, physicsClientId=self.client)
        if self._anchors[arm]:
            self._touch()
        self._anchors[arm] = []
        self._anchor_nodes[arm] = []
        self.arms.set_fingers(arm, closed=False)

    def is_holding(self, arm: str) -> bool:
        return bool(self._anchors[self.arms.check_arm(arm)])

    def _holding_any(self) -> bool:
        return any(self._anchors[a] for a in ARMS)

    def held_nodes(self, arm: str) -> tuple[int, ...]:
        """Cloth node indices anchored to ``arm``'s gripper (empty when not holding)."""
        return tuple(sorted(self._held_nodes(self.arms.check_arm(arm))))

    def camera(self, name: str = "overhead") -> PinholeCamera:
        return self._camera(name).model

    def capture(self, camera: str = "overhead") -> RGBDFrame:
        return self._camera(camera).render(self._time_s)

    def _camera(self, name: str) -> SimCamera:
        if name not in self.cameras:
            raise UnknownName("camera", name, self.cameras)
        return self.cameras[name]

    # ---- simulator-only ground truth and setup ----------------------------------------------
    @property
    def garment(self) -> GarmentMesh:
        return self.mesh

    @property
    def cloth_body_id(self) -> int:
        return self.cloth.body_id

    def cloth_nodes_m(self) -> np.ndarray:
        return self.cloth.nodes_m()

    def flat_nodes_m(self) -> np.ndarray:
        """The garment laid flat on the table (the coverage reference)."""
        return self._flat_nodes.copy()

    def keypoint_positions_m(self) -> dict[str, np.ndarray]:
        nodes = self.cloth.nodes_m()
        return {name: nodes[i].copy() for name, i in self.mesh.keypoints.items()}

    def mesh_coverage(self) -> float:
        return mesh_coverage(self.cloth.nodes_m(), self.mesh.triangles, self.mesh.flat_area_m2,
                             self.config.coverage)

    def cloth_state(self) -> ClothState:
        nodes = self.cloth.nodes_m()
        nodes.setflags(write=False)
        return ClothState(nodes)

    def set_cloth_state(self, state: ClothState | np.ndarray) -> None:
        """Teleport the cloth (velocities zeroed). Refused while a gripper holds cloth."""
        if self._holding_any():
            raise SimError("set_cloth_state while a gripper holds cloth; open the grippers first")
        nodes = state.nodes_m if isinstance(state, ClothState) else state
        self.cloth.set_nodes_m(nodes)
        self._prev_nodes = self.cloth.nodes_m()
        self._touch()

    def displace_cloth(self, dx_m: float, dy_m: float) -> None:
        """Slide the whole cloth across the table by (dx, dy) metres, as it lies (velocities zeroed):
        the optional backend method ``executive.faults`` uses to put the cloth partly out of the
        camera's view. Refused while the arms move or a gripper holds cloth. One physics step
        follows (the clock moves on by it), because the renderer draws a soft body as of the last
        step; a cloth moved past the table's edge falls, and the world reports it (``ClothUnstable``)."""
        d = np.array([dx_m, dy_m, 0.0], dtype=float)
        if not np.all(np.isfinite(d)):
            raise ConfigError(f"displace_cloth needs finite dx_m, dy_m, got {dx_m!r}, {dy_m!r}")
        if self.busy or self._holding_any():
            raise SimError("displace_cloth while the arms move or a gripper holds cloth")
        self.set_cloth_state(self.cloth.nodes_m() + d)
        self.step_physics(1)

    def set_joint_positions_rad(self, q14) -> None:
        """Teleport the arms (setup and tests). Refused while busy or holding cloth."""
        if self.busy or self._holding_any():
            raise SimError("set_joint_positions_rad while busy or holding cloth")
        q = self.dual_arm.check_q14(q14)
        self.arms.set_positions_rad(q)

    def tool_position_m(self, arm: str) -> np.ndarray:
        return self.arms.link_position_m(arm)

    def step_physics(self, n_steps: int) -> None:
        """Raw physics steps with the arms held (state generation); advances the clock."""
        for _ in range(int(n_steps)):
            p.stepSimulation(physicsClientId=self.client)
            self._time_s += self.physics_dt_s
            self.n_physics_steps += 1
        # Raw steps move cloth held by scripted proxies the world does not know about.
        self._touch()
        self._check_stable(self.cloth.nodes_m())

    def settle(self, max_s: float = 3.0) -> float:
        """Step until the cloth rests (or ``max_s``); returns the simulated seconds it took."""
        t0 = self._time_s
        self.hold(max_s, until_settled=True)
        while self.step():
            pass
        return self._time_s - t0

    def close(self) -> None:
        if self.client is not None and self.client >= 0:
            try:
                p.disconnect(self.client)
            except p.error:
                pass
            self.cloth.close()
            self.client = -1

    def __enter__(self) -> "PybulletWorld":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def stability_problem(nodes_m: np.ndarray, table_half_extent_m=(1.0, 0.8), table_z_m: float = 0.0,
                      max_sink_m: float = 0.01) -> str:
    """Why the cloth counts as broken, or '' when it is fine: non-finite nodes, nodes flung far off
    (explosion), nodes over the table more than ``max_sink_m`` below its top (fall-through), or
    most of the cloth below the top beside the table (fell off)."""
    if not np.all(np.isfinite(nodes_m)):
        return "non-finite node positions (explosion)"
    reach = max(table_half_extent_m) + 1.0
    if np.max(np.abs(nodes_m[:, :2])) > reach or np.max(nodes_m[:, 2]) > table_z_m + 2.5:
        return f"nodes flung beyond {reach:.1f} m (explosion)"
    low = np.min(nodes_m[:, 2])
    inside = (np.abs(nodes_m[:, 0]) < table_half_extent_m[0]) & (np.abs(nodes_m[:, 1]) < table_half_extent_m[1])
    if np.any(inside & (nodes_m[:, 2] < table_z_m - max_sink_m)):
        return f"nodes {-(low - table_z_m) * 100:.1f} cm below the table top (fall-through)"
    # Beside the table nothing holds the cloth up; once most of it hangs below the top it is
    # falling off (fold_tshirt seed 0 shot off the table's end after a release and fell 4 m
    # while the episode only saw an empty camera mask).
    median = float(np.median(nodes_m[:, 2]))
    if median < table_z_m - max_sink_m:
        return f"cloth fell off the table (median node {-(median - table_z_m) * 100:.1f} cm below the table top)"
    return ""
