"""Executive services built on the scripted tree fakes (tests/trees/fakes.py)."""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "trees"))

from fakes import FakeBackend, FakeWorld, fake_leaves, fake_perception, setup_kwargs  # noqa: E402

from executive.cell import Calibration, Cell  # noqa: E402
from executive.run import Services  # noqa: E402


def fake_services(world: FakeWorld, backend: FakeBackend | None = None, lines: list | None = None) -> Services:
    backend = backend or FakeBackend(world)
    sink = lines if lines is not None else []

    def cell(options, perception):
        return Cell(backend=backend, setup_kwargs=setup_kwargs(world, backend), calibration=Calibration(1000.0),
                    initial_state={"name": options.init, "seed": options.seed, "mesh_coverage": world.coverage})

    return Services(perception=lambda options: fake_perception(world), leaves=lambda: fake_leaves(world),
                    cell=cell, emit=sink.append)


# ---- a robot that moves, for the fault tests (executive/faults.py) --------------------------------
# The scripted FakeSkill leaves above only step the clock; a fault in a motion or a grasp means
# nothing to them. These leaves are the production SkillLeaf (its phase runner, failure guard,
# way back after a failure, interruption) with a fixed joint-space plan, on a backend whose joints
# follow the trajectories and whose grippers hold cloth from close to open.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "skills"))

import numpy as np  # noqa: E402
from skills_testkit import LinearPlanner, LinearTrajectory, PassClearance  # noqa: E402

from sim.errors import BusyError, TrajectoryMismatch  # noqa: E402
from skills.backend import ARMS, GraspReport  # noqa: E402
from skills.base import SkillLeaf  # noqa: E402
from skills.phases import CheckHolding, CloseGrippers, Move, OpenGrippers  # noqa: E402
from trees.deps import SkillLeaves  # noqa: E402
from trees.keys import RECENTRE_PARAMS_KEY  # noqa: E402

_KINEMATICS = {}


def kinematics():
    """(dual_arm, ik), built once: the real kinematics, no simulator."""
    if not _KINEMATICS:
        from kinematics.dls import DlsIK
        from kinematics.dual_arm import DualArm

        dual_arm = DualArm()
        _KINEMATICS.update(dual_arm=dual_arm, ik=DlsIK(dual_arm))
    return _KINEMATICS["dual_arm"], _KINEMATICS["ik"]


class MovingBackend(FakeBackend):
    """Joints follow the executed trajectory exactly; a trajectory that does not start at the
    joints is refused as the simulator refuses it; a closed gripper holds cloth until opened."""

    start_tolerance_rad = 0.02  # the simulator's (sim.world.WorldConfig)

    def __init__(self, world: FakeWorld, q0=None):
        super().__init__(world)
        self.q = np.array(kinematics()[0].q_home_rad if q0 is None else q0, dtype=float)
        self.holding = {arm: False for arm in ARMS}
        self._traj, self._t0, self._hold_until = None, 0.0, None
        self.executed = 0

    def joint_positions_rad(self):
        return self.q.copy()

    def execute(self, trajectory) -> None:
        if self.busy:
            raise BusyError("execute() while busy")
        err = float(np.max(np.abs(trajectory.positions_at(0.0) - self.q)))
        if err > self.start_tolerance_rad:
            raise TrajectoryMismatch(f"trajectory starts {err:.3f} rad away from the current joints "
                                     f"(tolerance {self.start_tolerance_rad} rad)")
        self._traj, self._t0 = trajectory, self.world.time_s
        self.executed += 1

    def hold(self, duration_s: float, until_settled: bool = True) -> None:
        if self.busy:
            raise BusyError("hold() while busy")
        self._hold_until = self.world.time_s + duration_s

    def step(self) -> bool:
        self.world.time_s += self.control_period_s
        if self._traj is not None:
            dt = self.world.time_s - self._t0
            self.q = np.asarray(self._traj.positions_at(min(dt, self._traj.duration_s)), dtype=float)
            if dt >= self._traj.duration_s - 1e-9:
                self._traj = None
        elif self._hold_until is not None and self.world.time_s >= self._hold_until - 1e-9:
            self._hold_until = None
        return self.busy

    @property
    def busy(self) -> bool:
        return self._traj is not None or self._hold_until is not None

    def stop(self) -> None:
        self._traj, self._hold_until = None, None
        self.stopped += 1

    def close_gripper(self, arm: str) -> GraspReport:
        self.holding[arm] = True
        return GraspReport(arm, True, 10)

    def open_gripper(self, arm: str) -> None:
        self.holding[arm] = False
        self.opened.append(arm)

    def is_holding(self, arm: str) -> bool:
        return self.holding[arm]


class MovingSkill(SkillLeaf):
    """Grasp with both arms, lift, check the grasp, swing, check again, release, go back; on
    success the world's coverage changes by the skill's gain (the FakeWorld's), and the recentre's
    pick & place carries the cloth box (FakeWorld.carry)."""

    params_type = object
    world: FakeWorld = None  # set per subclass
    lift_rad, swing_rad = 0.15, 0.2

    def initialise(self) -> None:
        self.world.calls.append((self.name, self.skill_name, None))
        super().initialise()

    def plan(self, inputs):
        self._params = inputs.params
        q0 = inputs.q_start_rad
        up = q0.copy()
        up[[1, 8]] += self.lift_rad
        over = up.copy()
        over[0] += self.swing_rad
        over[7] -= self.swing_rad
        return [CloseGrippers(ARMS), Move(LinearTrajectory([q0, up]), "lift"), CheckHolding(ARMS),
                Move(LinearTrajectory([up, over]), "swing"), CheckHolding(ARMS), OpenGrippers(ARMS),
                Move(LinearTrajectory([over, q0]), "retreat")]

    def _finish(self, success: bool):
        if success:
            self.world.coverage = max(0.0, self.world.coverage + self.world.gain.get(self.skill_name, 0.0))
            if self.params_key == RECENTRE_PARAMS_KEY:
                self.world.carry(self._params)
        return super()._finish(success)


def moving_leaves(world: FakeWorld) -> SkillLeaves:
    def make(skill):
        cls = type(f"Moving_{skill}", (MovingSkill,), {"skill_name": skill, "world": world})
        return lambda name, params_key: cls(name, params_key)

    return SkillLeaves(fling=make("fling"), pick_place=make("pick_place"), pick_drag=make("pick_drag"),
                       fold=make("fold"))


def moving_services(world: FakeWorld, backend=None, lines: list | None = None, masker=None) -> Services:
    """Services whose leaves move ``backend`` (a MovingBackend, or a wrapper around one); the
    perception is the fakes' except for ``masker`` (e.g. the production FabricMasker)."""
    from dataclasses import replace

    backend = backend if backend is not None else MovingBackend(world)
    dual_arm, ik = kinematics()
    sink = lines if lines is not None else []

    def cell(options, perception):
        kwargs = setup_kwargs(world, backend)
        kwargs.update(ik=ik, planner=LinearPlanner(), dual_arm=dual_arm, clearance=PassClearance())
        return Cell(backend=backend, setup_kwargs=kwargs, calibration=Calibration(1000.0),
                    initial_state={"name": options.init, "seed": options.seed, "mesh_coverage": world.coverage})

    def perception(options):
        kit = fake_perception(world)
        return kit if masker is None else replace(kit, masker=masker)

    return Services(perception=perception, leaves=lambda: moving_leaves(world), cell=cell, emit=sink.append)


def frame_checking_masker():
    """The production masker, set for the fakes' frames (a grey box on black, flat depth)."""
    from perception.mask import FabricMasker, MaskConfig

    return FabricMasker(MaskConfig(method="colour", workspace_xy_m=None, min_component_px=0, open_kernel_px=1))
