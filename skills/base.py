"""``SkillLeaf``: the py_trees leaf every primitive derives from.

``initialise`` reads the parameters and the observation from the blackboard and plans the whole
skill (a list of phases, see ``skills.phases``); ``update`` steps the backend once per tick and
advances the phases; ``terminate(INVALID)`` (an interrupting branch) stops the arms and opens both
grippers. The outcome goes to ``/skill/result`` as a ``SkillResult``.

A failure after the arms have moved (a missed grasp, cloth lost while lifting) stops the arms,
opens the grippers and then, still RUNNING, lifts the tools clear and takes the arms back to where
the skill began before the leaf returns FAILURE: left hovering over the cloth they would hide it
from the overhead camera on the next attempt and block the next approach.

Every skill's motions end in one place: ``update`` seeing the phase runner finish. There the arms
are compared with where the skill's last motion (``PhaseRunner.last_move``) ends; farther than
``ArrivalConfig.tolerance_rad`` on any joint (the motion was cut short, or an arm could not follow)
fails the skill as ``StoppedShort`` (category STOPPED_SHORT, with the numbers), and the way back
to the start follows as after any other failure. An earlier motion cut short is met by the next
one, which starts from the measured joints: re-planned from them (``Move.replan``) or refused by
the backend.

Dependencies arrive by keyword through ``tree.setup(backend=..., ik=..., planner=...,
dual_arm=..., clearance=...)``; ``arrival=ArrivalConfig(...)`` is optional.

``phase_times`` says where the skill's backend time went: one ``skills.phases.PhaseTime`` per
phase started, the way back after a failure included; their durations add up to the result's
``duration_s``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import py_trees
from py_trees.common import Access, Status

from kinematics.camera import RGBDFrame
from kinematics.errors import ConfigError, FabricFoldError, PerceptionError, TrajectoryRefused, UnreachablePose
from skills.approach import raised
from skills.backend import ARMS, RobotBackend
from skills.config import ArrivalConfig
from skills.errors import (BackendFailure, FailureCategory, InvalidSkillInput, SkillFailure, StoppedShort,
                           UnreachableGrasp)
from skills.motion import MotionPlanner
from skills.params import OBS_FRAME_KEY, OBS_MASK_KEY, SKILL_RESULT_KEY, SkillResult
from skills.phases import Move, OpenGrippers, PhaseRunner, PhaseTime

REQUIRED_DEPENDENCIES = ("backend", "ik", "planner", "dual_arm", "clearance")


@dataclass(frozen=True)
class SkillInputs:
    """What a planner gets: the parameters, the observation they refer to, and where the arms are."""

    params: object
    frame: RGBDFrame
    mask: np.ndarray | None
    q_start_rad: np.ndarray  # (14,)


@dataclass(frozen=True)
class TrackingSample:
    """Commanded vs measured tool positions during a trajectory, at one control step."""

    phase: str
    t_s: float  # since the trajectory started
    error_m: float  # the larger of the two arms' tool position errors


class SkillLeaf(py_trees.behaviour.Behaviour):
    """Base of the primitive leaves. Subclasses set ``skill_name`` and ``params_type`` and
    implement ``plan(inputs) -> list[Phase]``."""

    skill_name = "skill"
    params_type: type = object
    recovery_lift_m = 0.08  # after a failure: straight up this far before going back to the start

    def __init__(self, name: str, params_key: str):
        if not name:
            raise ConfigError("every skill leaf needs a name")
        if not params_key or not params_key.startswith("/"):
            raise ConfigError(f"params_key must be an absolute blackboard key, got {params_key!r}")
        super().__init__(name=name)
        self.params_key = params_key
        self.blackboard = self.attach_blackboard_client(name=name)
        self.blackboard.register_key(key=params_key, access=Access.READ)
        self.blackboard.register_key(key=OBS_FRAME_KEY, access=Access.READ)
        self.blackboard.register_key(key=OBS_MASK_KEY, access=Access.READ)
        self.blackboard.register_key(key=SKILL_RESULT_KEY, access=Access.WRITE)
        self.backend: RobotBackend | None = None
        self.motion: MotionPlanner | None = None
        self.arrival = ArrivalConfig()
        self._runner: PhaseRunner | None = None
        self._recovery: PhaseRunner | None = None
        self._backend_failed = False  # a broken backend is not asked to move again
        self._q_start_rad: np.ndarray | None = None
        self._failure: str = ""
        self._category = FailureCategory.NONE
        self._start_time_s = 0.0
        self._caught_cloth = False
        self._phase_steps = 0
        self._tracked_phase = None
        self.tracking: list[TrackingSample] = []
        self.last_plan_labels: tuple[str, ...] = ()
        self._runners: list[PhaseRunner] = []  # this run's plan and, after a failure, the way back
        self.phase_times: tuple[PhaseTime, ...] = ()

    # ---- dependency injection ------------------------------------------------------------
    def setup(self, **kwargs) -> None:
        missing = [k for k in REQUIRED_DEPENDENCIES if kwargs.get(k) is None]
        if missing:
            raise ConfigError(f"skill leaf {self.name!r} needs {', '.join(missing)} passed to tree.setup(...)")
        self.backend = kwargs["backend"]
        self.motion = MotionPlanner(kwargs["dual_arm"], kwargs["ik"], kwargs["planner"], kwargs["clearance"])
        arrival = kwargs.get("arrival")
        if arrival is not None and not isinstance(arrival, ArrivalConfig):
            raise ConfigError(f"skill leaf {self.name!r}: arrival must be an ArrivalConfig, "
                              f"got {type(arrival).__name__}")
        self.arrival = arrival or ArrivalConfig()

    # ---- to implement ----------------------------------------------------------------------
    def plan(self, inputs: SkillInputs) -> list:
        raise NotImplementedError

    # ---- py_trees hooks ---------------------------------------------------------------------
    def initialise(self) -> None:
        if self.backend is None or self.motion is None:
            raise ConfigError(f"skill leaf {self.name!r} was ticked before setup(backend=..., ...)")
        self._failure = ""
        self._category = FailureCategory.NONE
        self._caught_cloth = False
        self._runner = None
        self._recovery = None
        self._backend_failed = False
        self._q_start_rad = np.asarray(self.backend.joint_positions_rad(), dtype=float).copy()
        self.tracking = []
        self._tracked_phase = None
        self._runners = []
        self.phase_times = ()
        self._start_time_s = self.backend.time_s()
        phases = self._guarded(lambda: self.plan(self._read_inputs()))
        if self._failure:
            return
        self.last_plan_labels = tuple(p.label for p in phases)
        self._runner = PhaseRunner(self.backend, phases)
        self._runners.append(self._runner)
        self._guarded(self._runner.start)
        self._note_phase()
        if self._failure:
            self._abort_motion()
            self._begin_recovery()

    def update(self) -> Status:
        if self._recovery is not None:
            return self._tick_recovery()
        if self._failure:
            return self._finish(False)
        running = self._guarded(self._runner.tick)
        if not running and not self._failure:
            self._guarded(self._check_arrival)
        self._note_phase()
        if self._failure:
            self._abort_motion()
            if self._begin_recovery():
                return Status.RUNNING
            return self._finish(False)
        self._record_tracking()
        if running:
            return Status.RUNNING
        return self._finish(True)

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._recovery is not None:
            self._abort_motion()
            self._write_result(False, f"{self._failure} (interrupted while returning to the start)")
            self._recovery = self._runner = None
            return
        if new_status == Status.INVALID and self._runner is not None and not self._runner.finished:
            self._abort_motion()
            self._write_result(False, f"interrupted by a higher-priority branch"
                                      f" during {self._runner.current.label if self._runner.current else 'start'}")
            self._runner = None

    # ---- helpers ----------------------------------------------------------------------------
    def _read_inputs(self) -> SkillInputs:
        bb = self.blackboard
        if not bb.exists(self.params_key):
            raise InvalidSkillInput(f"no parameters at blackboard key {self.params_key}")
        params = bb.get(self.params_key)
        if not isinstance(params, self.params_type):
            raise InvalidSkillInput(f"{self.params_key} holds {type(params).__name__}, "
                                    f"{self.skill_name} needs {self.params_type.__name__}")
        if not bb.exists(OBS_FRAME_KEY):
            raise InvalidSkillInput(f"no observation at blackboard key {OBS_FRAME_KEY}")
        frame = bb.get(OBS_FRAME_KEY)
        if not isinstance(frame, RGBDFrame):
            raise InvalidSkillInput(f"{OBS_FRAME_KEY} holds {type(frame).__name__}, not an RGBDFrame")
        mask = bb.get(OBS_MASK_KEY) if bb.exists(OBS_MASK_KEY) else None
        q = np.asarray(self.backend.joint_positions_rad(), dtype=float).copy()
        return SkillInputs(params, frame, None if mask is None else np.asarray(mask, dtype=bool), q)

    def _check_arrival(self) -> None:
        """Raise ``StoppedShort`` when the arms are not where the skill's last motion ends."""
        last = self._runner.last_move
        if last is None:
            return
        traj = last.trajectory
        q_end = np.asarray(traj.positions_at(traj.duration_s), dtype=float)
        q_now = np.asarray(self.backend.joint_positions_rad(), dtype=float)
        da = self.motion.dual_arm
        errors, joints = {}, {}
        for arm in ARMS:
            diff = np.abs(q_now[da.arm_slice(arm)] - q_end[da.arm_slice(arm)])
            errors[arm], joints[arm] = float(diff.max()), int(diff.argmax()) + 1
        if max(errors.values()) > self.arrival.tolerance_rad:
            raise StoppedShort(last.label, errors, joints, self.motion.tool_distance_m(q_end, q_now),
                               self.arrival.tolerance_rad)

    def _fail(self, failure: SkillFailure) -> None:
        self._failure, self._category = failure.reason, failure.category

    def _guarded(self, fn):
        """Run planning/execution code, turning deliberate errors into a failure reason."""
        try:
            return fn()
        except SkillFailure as e:
            self._fail(e)
        except UnreachablePose as e:
            self._fail(UnreachableGrasp(str(e)))
        except TrajectoryRefused as e:
            # The planner's own refusals (joint limits, a tool line leaving the workspace) mean the
            # motion cannot be done; clearance refusals arrive as ClearanceRefused above.
            self._fail(UnreachableGrasp(f"trajectory refused: {e}"))
        except (ConfigError, PerceptionError) as e:
            self._fail(InvalidSkillInput(str(e)))
        except FabricFoldError as e:  # the backend's own failures (e.g. a simulator explosion)
            self._fail(BackendFailure(f"{type(e).__name__}: {e}"))
            self._backend_failed = True
        return False

    # ---- recovery after a failure -------------------------------------------------------------
    def _begin_recovery(self) -> bool:
        """Plan and start the way back after a failure; False when there is nothing to undo or no
        safe way back (the arms then stay where they stopped, grippers open)."""
        if self._backend_failed or self._runner is None or not any(isinstance(p, Move) for p in self._runner.started):
            return False
        q_now = np.asarray(self.backend.joint_positions_rad(), dtype=float)
        if float(np.max(np.abs(q_now - self._q_start_rad))) < 1e-3:
            return False
        try:
            phases = self._recovery_phases(q_now)
        except FabricFoldError as e:
            self._failure += f"; arms left in place: no way back ({e})"
            return False
        self._recovery = PhaseRunner(self.backend, phases)
        self._runners.append(self._recovery)
        return self._tick_guarded_recovery(start=True)

    def _recovery_phases(self, q_now: np.ndarray) -> list:
        motion, da = self.motion, self.motion.dual_arm
        up = {arm: raised(da.fk(arm, q_now[da.arm_slice(arm)]), self.recovery_lift_m) for arm in ARMS}
        try:
            (q_up,) = motion.chain(q_now, [up])
            goals = [q_up, self._q_start_rad]
        except UnreachablePose:  # already high (a fling): go straight back
            goals = [self._q_start_rad]
        return [OpenGrippers(ARMS), Move(motion.trajectory(q_now, goals), "return to start")]

    def _tick_guarded_recovery(self, start: bool = False) -> bool:
        """Advance the recovery; True while it runs. A failure of the way back ends it."""
        try:
            if start:
                self._recovery.start()
                return not self._recovery.finished
            return self._recovery.tick()
        except FabricFoldError as e:
            # The way back broke the backend (a simulator explosion): that, not the missed grasp,
            # is what the tree must act on.
            self._abort_motion()
            self._fail(BackendFailure(f"{type(e).__name__}: {e} (returning to the start after: "
                                           f"{self._failure})"))
            self._backend_failed = True
            self._recovery = None
            return False

    def _tick_recovery(self) -> Status:
        if self._tick_guarded_recovery():
            return Status.RUNNING
        self._recovery = None
        return self._finish(False)

    def _note_phase(self) -> None:
        if self._runner is not None:
            self._caught_cloth = self._caught_cloth or self._runner.caught_cloth

    def _record_tracking(self) -> None:
        current = self._runner.last_stepped if self._runner else None
        if not isinstance(current, Move):
            self._tracked_phase = None
            return
        if current is not self._tracked_phase:
            self._tracked_phase, self._phase_steps = current, 0
        self._phase_steps += 1
        t = self._phase_steps * self.backend.control_period_s
        traj = current.trajectory
        commanded = traj.positions_at(min(t, traj.duration_s))
        measured = self.backend.joint_positions_rad()
        err = self.motion.tool_distance_m(commanded, measured)
        self.tracking.append(TrackingSample(current.label, t, err))

    @property
    def max_tracking_error_m(self) -> float:
        return max((s.error_m for s in self.tracking), default=0.0)

    def _abort_motion(self) -> None:
        self.backend.stop()
        for arm in ARMS:
            self.backend.open_gripper(arm)

    def _finish(self, success: bool) -> Status:
        self._write_result(success, "" if success else self._failure)
        self._runner = None
        return Status.SUCCESS if success else Status.FAILURE

    def _write_result(self, success: bool, reason: str) -> None:
        self.phase_times = tuple(t for runner in self._runners for t in runner.timings)
        self.blackboard.set(SKILL_RESULT_KEY, SkillResult(
            skill=self.skill_name, success=success, reason=reason,
            duration_s=float(self.backend.time_s() - self._start_time_s),
            caught_cloth=self._caught_cloth,
            category=FailureCategory.NONE if success else (self._category or FailureCategory.SKILL)))
