"""A fault-injecting ``RobotBackend``: wraps any backend and, by a seeded schedule, makes it fail
the way a real cell does, so that tests and ``benchmarks.faults`` can check the tree's response.

Fault types (``FaultType``):

- ``slip``: the cloth slips out of one or both grippers mid-motion (the wrapped backend's
  ``open_gripper``, fired at the first scheduled motion step where a listed gripper holds cloth).
- ``stop_short``: an arm stops short of its target: the executing trajectory is cut (``stop``) at
  the scheduled motion step and the motion reports itself finished.
- ``bad_frame``: the scheduled overhead capture comes back with NaN depth, zero depth, a bare
  table (nothing to segment: an empty mask) or unchanged from the previous capture (stale).
- ``backend_exception``: the backend raises ``InjectedBackendError`` in the middle of a motion.
- ``off_view``: just before the scheduled overhead capture, the cloth slides ``shift_m`` across the
  table, so that part of it lies outside the overhead camera's view. The wrapped backend must offer
  the optional ``displace_cloth(dx_m, dy_m)`` (the dry-run world and the test cells do; a real cell
  cannot move its cloth on command); without it the fault is not injectable and goes to
  ``not_injectable`` with the reason, never to ``log``. It waits for a capture with the arms still
  and the grippers empty: a cloth in a gripper does not slide.
- ``hung``: from the scheduled motion step on, ``step`` makes no progress: the clock stops and the
  motion never finishes (``executive.loop``'s watchdog is what must notice).

Motion steps count the ``step`` calls made while an ``execute`` is in progress (holds excluded),
from 1 over the whole episode; captures count overhead ``capture`` calls from 1. Every fault fires
once; ``log`` records each one that fired (a fault whose moment never comes is not injected).
"""
from __future__ import annotations

import enum
import math
import random
from dataclasses import dataclass, replace

import numpy as np

from kinematics.errors import ConfigError, FabricFoldError
from skills.backend import ARMS, GraspReport


class FaultType(enum.Enum):
    SLIP = "slip"
    STOP_SHORT = "stop_short"
    BAD_FRAME = "bad_frame"
    BACKEND_EXCEPTION = "backend_exception"
    OFF_VIEW = "off_view"
    HUNG = "hung"


FRAME_FAULTS = ("nan_depth", "zero_depth", "empty_mask", "stale")
_MOTION_FAULTS = (FaultType.SLIP, FaultType.STOP_SHORT, FaultType.BACKEND_EXCEPTION, FaultType.HUNG)
# off_view's draw: along the world y axis, 0.3-0.5 m either way. The table reaches past the overhead
# view only there (the dry-run's: 0.8 m half-depth, of which the camera sees 0.47 m); along x the arm
# bases stand at the view's edge. A flat dry-run towel (0.4 m deep) lying at the centre then has
# 8-58 % of its depth out of view and stays on the table; the test cells' box 23-57 %. A small
# crumpled pile may stay in view, and then there is nothing to detect.
_OFF_VIEW_SHIFT_M = (0.3, 0.5)


class InjectedBackendError(FabricFoldError):
    """What a ``backend_exception`` fault raises: the robot (driver or simulator) failed mid-motion."""


@dataclass(frozen=True)
class Fault:
    kind: FaultType
    at: int  # motion step (slip, stop_short, backend_exception, hung) or capture number (bad_frame, off_view), from 1
    arms: tuple[str, ...] = ARMS  # slip: the grippers that lose the cloth
    frame: str = "nan_depth"  # bad_frame: one of FRAME_FAULTS
    shift_m: tuple[float, float] = (0.0, 0.3)  # off_view: (dx, dy) the cloth slides, world frame

    def __post_init__(self):
        if not isinstance(self.kind, FaultType):
            raise ConfigError(f"Fault.kind must be a FaultType, got {self.kind!r}")
        if self.at < 1:
            raise ConfigError(f"Fault.at counts from 1, got {self.at}")
        if not self.arms or set(self.arms) - set(ARMS):
            raise ConfigError(f"Fault.arms must be a non-empty subset of {ARMS}, got {self.arms}")
        if self.frame not in FRAME_FAULTS:
            raise ConfigError(f"Fault.frame must be one of {FRAME_FAULTS}, got {self.frame!r}")
        if self.kind is FaultType.BAD_FRAME and self.frame == "stale" and self.at < 2:
            raise ConfigError("a stale frame repeats an earlier capture: Fault.at must be >= 2")
        shift = tuple(self.shift_m)
        if len(shift) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in shift):
            raise ConfigError(f"Fault.shift_m must be two finite numbers (dx, dy) in metres, got {self.shift_m!r}")
        if self.kind is FaultType.OFF_VIEW and shift == (0.0, 0.0):
            raise ConfigError("an off_view fault must move the cloth: Fault.shift_m is (0, 0)")

    def describe(self) -> str:
        if self.kind is FaultType.SLIP:
            return f"slip ({'+'.join(self.arms)}) at motion step {self.at}"
        if self.kind is FaultType.BAD_FRAME:
            return f"bad frame ({self.frame}) at capture {self.at}"
        if self.kind is FaultType.OFF_VIEW:
            dx, dy = self.shift_m
            return f"off view (cloth moved {dx:+.2f}, {dy:+.2f} m) at capture {self.at}"
        return f"{self.kind.value} at motion step {self.at}"


@dataclass(frozen=True)
class FaultSchedule:
    faults: tuple[Fault, ...] = ()
    seed: int | None = None  # the seed ``draw`` used, for the record

    @classmethod
    def draw(cls, seed: int, kinds=tuple(FaultType), count: int = 1, motion_steps: tuple[int, int] = (1, 60),
             captures: tuple[int, int] = (2, 6)) -> "FaultSchedule":
        """``count`` faults of types drawn from ``kinds``, at motion steps / captures drawn
        uniformly from the inclusive ranges; the same seed gives the same schedule."""
        kinds = tuple(FaultType(k) for k in kinds)
        if count < 0 or not kinds:
            raise ConfigError("FaultSchedule.draw needs count >= 0 and at least one fault type")
        rng = random.Random(seed)
        faults = []
        for _ in range(count):
            kind = rng.choice(kinds)
            if kind is FaultType.BAD_FRAME:
                faults.append(Fault(kind, rng.randint(*captures), frame=rng.choice(FRAME_FAULTS)))
            elif kind is FaultType.OFF_VIEW:
                at = rng.randint(*captures)
                dy = rng.choice((-1.0, 1.0)) * round(rng.uniform(*_OFF_VIEW_SHIFT_M), 3)
                faults.append(Fault(kind, at, shift_m=(0.0, dy)))
            else:
                arms = rng.choice((("left",), ("right",), ARMS)) if kind is FaultType.SLIP else ARMS
                faults.append(Fault(kind, rng.randint(*motion_steps), arms=arms))
        return cls(tuple(faults), seed)


@dataclass(frozen=True)
class InjectedFault:
    """A fault that fired: when (backend clock) and what it did."""

    fault: Fault
    time_s: float
    detail: str

    @property
    def kind(self) -> FaultType:
        return self.fault.kind


@dataclass
class _Motion:
    duration_s: float
    start_s: float


class FaultyBackend:
    """``RobotBackend`` around ``inner`` that injects ``schedule``'s faults; everything else passes through."""

    def __init__(self, inner, schedule: FaultSchedule):
        self.inner = inner
        self.schedule = schedule
        self.control_period_s = inner.control_period_s
        self.log: list[InjectedFault] = []
        # (fault, why) for the scheduled faults ``inner`` cannot produce: never pending, never logged
        self.not_injectable: tuple[tuple[Fault, str], ...] = tuple(
            (f, why) for f in schedule.faults if (why := self._cannot(f)))
        self._pending: list[Fault] = [f for f in schedule.faults if not self._cannot(f)]
        self._motion: _Motion | None = None
        self._motion_steps = 0
        self._captures = 0
        self._hung = False
        self._last_frame = None

    # ---- faults -------------------------------------------------------------------------------
    def _cannot(self, fault: Fault) -> str:
        """Why ``inner`` cannot produce ``fault`` ("" when it can)."""
        if fault.kind is FaultType.OFF_VIEW and not callable(getattr(self.inner, "displace_cloth", None)):
            return (f"{type(self.inner).__name__} cannot move the cloth (no displace_cloth(dx_m, dy_m)): "
                    f"{fault.describe()} not injectable")
        return ""

    def _due(self, kinds, count: int) -> list[Fault]:
        return [f for f in self._pending if f.kind in kinds and f.at <= count]

    def _fired(self, fault: Fault, detail: str) -> None:
        self._pending.remove(fault)
        self.log.append(InjectedFault(fault, float(self.inner.time_s()), detail))

    @property
    def hung(self) -> bool:
        return self._hung

    # ---- RobotBackend ------------------------------------------------------------------------
    def joint_positions_rad(self) -> np.ndarray:
        return self.inner.joint_positions_rad()

    def execute(self, trajectory) -> None:
        self.inner.execute(trajectory)
        self._motion = _Motion(float(trajectory.duration_s) if trajectory is not None else 0.0,
                               float(self.inner.time_s()))

    def hold(self, duration_s: float, until_settled: bool = True) -> None:
        self.inner.hold(duration_s, until_settled)
        self._motion = None

    def step(self) -> bool:
        if self._hung:
            return True  # no progress: the clock stands still and the activity never ends
        if self._motion is not None:
            self._motion_steps += 1
            for fault in self._due(_MOTION_FAULTS, self._motion_steps):
                if self._inject(fault):
                    return fault.kind is FaultType.HUNG
        busy = self.inner.step()
        if not busy:
            self._motion = None
        return busy

    def _inject(self, fault: Fault) -> bool:
        """Apply a due motion fault; True when it ends this step (stop_short, hung)."""
        step = self._motion_steps
        if fault.kind is FaultType.SLIP:
            held = [a for a in fault.arms if self.inner.is_holding(a)]
            if not held:
                return False  # nothing to lose yet: wait for a motion that carries cloth
            for arm in held:
                self.inner.open_gripper(arm)
            self._fired(fault, f"cloth slipped out of the {'+'.join(held)} gripper(s) at motion step {step}")
            return False
        if fault.kind is FaultType.STOP_SHORT:
            m = self._motion
            left = max(m.duration_s - (float(self.inner.time_s()) - m.start_s), 0.0)
            self.inner.stop()
            self._motion = None
            self._fired(fault, f"trajectory cut {left:.2f} s before its end at motion step {step}")
            return True
        if fault.kind is FaultType.BACKEND_EXCEPTION:
            self._fired(fault, f"backend raised at motion step {step}")
            raise InjectedBackendError(f"injected fault: the backend raised mid-motion (motion step {step})")
        self._hung = True
        self._fired(fault, f"backend stopped making progress at motion step {step}")
        return True

    @property
    def busy(self) -> bool:
        return True if self._hung else self.inner.busy

    def stop(self) -> None:
        self.inner.stop()
        self._motion = None

    def close_gripper(self, arm: str) -> GraspReport:
        return self.inner.close_gripper(arm)

    def open_gripper(self, arm: str) -> None:
        self.inner.open_gripper(arm)

    def is_holding(self, arm: str) -> bool:
        return self.inner.is_holding(arm)

    def capture(self, camera: str = "overhead"):
        if camera != "overhead":
            return self.inner.capture(camera)
        self._captures += 1
        self._displace_due()
        frame = self.inner.capture(camera)
        previous, self._last_frame = self._last_frame, frame
        for fault in self._due((FaultType.BAD_FRAME,), self._captures):
            if fault.frame == "stale":
                if previous is None:
                    continue
                self._fired(fault, f"capture {self._captures} repeated the previous frame")
                self._last_frame = previous
                return previous
            self._fired(fault, f"capture {self._captures}: {fault.frame.replace('_', ' ')}")
            return _spoil(frame, fault.frame)
        return frame

    def _displace_due(self) -> None:
        """Slide the cloth for a due off_view fault, between motions and with nothing held."""
        for fault in self._due((FaultType.OFF_VIEW,), self._captures):
            if self.inner.busy or any(self.inner.is_holding(a) for a in ARMS):
                continue  # a later capture, once the arms are still and the grippers empty
            dx, dy = fault.shift_m
            self.inner.displace_cloth(float(dx), float(dy))
            self._fired(fault, f"cloth moved ({dx:+.2f}, {dy:+.2f}) m across the table before capture {self._captures}")

    def camera(self, name: str = "overhead"):
        return self.inner.camera(name)

    def time_s(self) -> float:
        return self.inner.time_s()


def _spoil(frame, how: str):
    depth = np.asarray(frame.depth_m, dtype=float)
    if how == "nan_depth":
        return replace(frame, depth_m=np.full_like(depth, np.nan))
    if how == "zero_depth":
        return replace(frame, depth_m=np.zeros_like(depth))
    # empty_mask: a bare table: every pixel the image border's median colour, depth the farthest
    # reading (a flat table seen straight down is at one camera depth)
    rgb = np.asarray(frame.rgb)
    border = np.concatenate([rgb[0], rgb[-1], rgb[:, 0], rgb[:, -1]])
    table = np.median(border, axis=0).astype(rgb.dtype)
    far = float(np.nanmax(depth)) if np.isfinite(depth).any() else 1.0
    return replace(frame, rgb=np.broadcast_to(table, rgb.shape).copy(), depth_m=np.full_like(depth, far),
                   segmentation=None)


__all__ = ["FRAME_FAULTS", "Fault", "FaultSchedule", "FaultType", "FaultyBackend", "InjectedBackendError",
           "InjectedFault"]
