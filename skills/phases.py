"""The steps a skill plan is made of, and the runner that advances them one control period at a time.

A plan is a queue of phases. A phase starts an activity on the backend (a trajectory, a hold, a
gripper action) and reports when it is over; a phase may also hand back further phases that it
planned from the state the robot is actually in when it starts (``Replan``), which is how closed-loop
parts such as the fling's stretch feed the open-loop parts after them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

from skills.backend import ARMS, GraspReport, RobotBackend, TimedJointPath
from skills.errors import NoClothGrasped


class Phase(Protocol):
    label: str

    def start(self, backend: RobotBackend) -> Sequence["Phase"]:
        """Begin; return phases to run right after this one (usually none)."""

    def done(self, backend: RobotBackend) -> bool:
        """Called after each backend step (and once right after ``start``)."""


@dataclass
class Move:
    """Follow one joint trajectory.

    Plans are made ahead from the joints each earlier trajectory ends at; the arms arrive there
    only within tracking error. With ``replan`` given, a start more than ``start_tolerance_rad``
    away from the measured joints is re-planned from them (same goal) instead of jumping.
    """

    trajectory: TimedJointPath
    label: str = "move"
    replan: Callable[[object], TimedJointPath] | None = None
    start_tolerance_rad: float = 2e-3

    def start(self, backend):
        if self.replan is not None:
            q = backend.joint_positions_rad()
            if float(abs(q - self.trajectory.positions_at(0.0)).max()) > self.start_tolerance_rad:
                self.trajectory = self.replan(q)
        backend.execute(self.trajectory)
        return ()

    def done(self, backend):
        return not backend.busy


@dataclass
class Hold:
    """Keep the arms still while the cloth moves (after a release, or to let a lifted cloth swing out)."""

    duration_s: float
    until_settled: bool = True
    label: str = "hold"

    def start(self, backend):
        backend.hold(self.duration_s, self.until_settled)
        return ()

    def done(self, backend):
        return not backend.busy


@dataclass
class CloseGrippers:
    """Close grippers; with ``require_cloth`` a gripper that caught nothing fails the skill."""

    arms: tuple[str, ...]
    require_cloth: bool = True
    label: str = "grasp"
    reports: list[GraspReport] = field(default_factory=list)

    def start(self, backend):
        for arm in self.arms:
            report = backend.close_gripper(arm)
            self.reports.append(report)
            if self.require_cloth and not report.caught_cloth:
                raise NoClothGrasped(arm, "closed on no cloth")
        return ()

    def done(self, backend):
        return True


@dataclass
class OpenGrippers:
    arms: tuple[str, ...]
    label: str = "release"

    def start(self, backend):
        for arm in self.arms:
            backend.open_gripper(arm)
        return ()

    def done(self, backend):
        return True


@dataclass
class CheckHolding:
    """After a lift: the cloth must still hang from every listed gripper (it may have slipped)."""

    arms: tuple[str, ...]
    label: str = "check grasp"

    def start(self, backend):
        for arm in self.arms:
            if not backend.is_holding(arm):
                raise NoClothGrasped(arm, "lost the cloth while lifting")
        return ()

    def done(self, backend):
        return True


@dataclass
class Replan:
    """Plan the next phases from the joints the robot has now (the previous phase's outcome)."""

    build: Callable[[RobotBackend], Sequence[Phase]]
    label: str = "replan"

    def start(self, backend):
        return tuple(self.build(backend))

    def done(self, backend):
        return True


@dataclass(frozen=True)
class PhaseTime:
    """The backend-clock time one started phase took: the control periods stepped while it was the
    current phase. Instant phases (grippers, checks, replans) take 0 s."""

    label: str
    phase_type: str  # the phase's class name: "Move", "Hold", "CloseGrippers", "StretchUntilTaut", ...
    start_s: float  # backend clock when it started
    duration_s: float
    cloth_held: bool  # a gripper held cloth when it started

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s


class PhaseRunner:
    """Runs phases in order; ``tick`` steps the backend at most once. Errors propagate.

    ``timings`` says where the backend time went, one ``PhaseTime`` per started phase; their
    durations add up to the time the runner stepped the backend."""

    def __init__(self, backend: RobotBackend, phases: Sequence[Phase]):
        self._backend = backend
        self._queue: list[Phase] = list(phases)
        self.current: Phase | None = None
        self.last_stepped: Phase | None = None  # the phase the latest backend step belonged to
        self.started: list[Phase] = []
        self._clock: list[list] = []  # per started phase: [start_s, stepped_s, cloth_held]

    @property
    def finished(self) -> bool:
        return self.current is None and not self._queue

    def _advance(self) -> None:
        # Instant phases (grippers, replans) chain within one tick; stop at the first that takes time.
        while self.current is None or self.current.done(self._backend):
            if not self._queue:
                self.current = None
                return
            self.current = self._queue.pop(0)
            self.started.append(self.current)
            self._clock.append([float(self._backend.time_s()), 0.0, self._holding()])
            follow_ups = self.current.start(self._backend)
            self._queue[0:0] = list(follow_ups)

    def start(self) -> None:
        self._advance()

    def _holding(self) -> bool:
        return any(self._backend.is_holding(arm) for arm in ARMS)

    @property
    def timings(self) -> tuple[PhaseTime, ...]:
        return tuple(PhaseTime(phase.label, type(phase).__name__, start, stepped, held)
                     for phase, (start, stepped, held) in zip(self.started, self._clock))

    @property
    def last_move(self) -> Move | None:
        """The last ``Move`` started: once the runner has finished, the skill's final motion."""
        return next((p for p in reversed(self.started) if isinstance(p, Move)), None)

    @property
    def caught_cloth(self) -> bool:
        """Whether any grasp so far caught cloth."""
        return any(r.caught_cloth for p in self.started if isinstance(p, CloseGrippers) for r in p.reports)

    def tick(self) -> bool:
        """Advance one control period; True while phases remain."""
        if self.finished:
            return False
        self.last_stepped = None
        if self._backend.busy:
            self.last_stepped = self.current
            t0 = self._backend.time_s()
            self._backend.step()
            # The current phase is the last one started: the step's time is its time.
            self._clock[-1][1] += float(self._backend.time_s() - t0)
        self._advance()
        return not self.finished
