"""The tick loop. Time is the backend's: a skill leaf advances the backend one control period per
tick (simulated seconds in the dry-run, the controller's clock on a real cell), and the loop's
limits are on that clock, not on the wall clock.

Ctrl-C (KeyboardInterrupt, and ``executive.run``'s SIGTERM, which raises a subclass of it) stops
the tree with INVALID, which makes a running skill leaf cancel its motion and open the grippers; the
loop then stops the backend and opens both grippers itself too (a leaf may have been between
phases), and reports ``INTERRUPTED``.

Two more ways out end the episode as a failure with a reason (on the blackboard's
``/episode/failure_reason``, which the summary reports), after the same halt:

- ``ERROR``: a deliberate error (``FabricFoldError``, a configuration error excepted) came out of
  a tick that no leaf turned into a failure, e.g. a backend raising outside a skill leaf's guard.
  Other exceptions are bugs: they halt the robot and propagate.
- ``HUNG``: the watchdog. The backend clock stood still for ``stall_ticks`` ticks in a row and
  ``stall_wall_s`` seconds of wall time: a backend call that makes no progress. Both bounds must
  pass, so one long planning tick (wall time, no backend time) or a few quick bookkeeping ticks do
  not trip it.
"""
from __future__ import annotations

import contextlib
import signal
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import py_trees
from py_trees.common import Status

from kinematics.errors import ConfigError, FabricFoldError
from skills.backend import ARMS
from trees.keys import FAILURE_REASON_KEY

# The watchdog's defaults, for ``LoopConfig()`` as ``executive.episode`` builds it. A real or
# simulated cell's ticks take milliseconds, so the defaults trip after half a minute of no
# progress; fakes tick in microseconds, and tests and ``benchmarks.faults`` shorten the wall bound
# with ``watchdog_defaults``.
_WATCHDOG = {"stall_ticks": 200, "stall_wall_s": 30.0}


@contextlib.contextmanager
def watchdog_defaults(stall_ticks: int | None = None, stall_wall_s: float | None = None):
    """Within the block, ``LoopConfig()`` gets these watchdog bounds by default."""
    saved = dict(_WATCHDOG)
    if stall_ticks is not None:
        _WATCHDOG["stall_ticks"] = stall_ticks
    if stall_wall_s is not None:
        _WATCHDOG["stall_wall_s"] = stall_wall_s
    try:
        yield
    finally:
        _WATCHDOG.update(saved)


@dataclass(frozen=True)
class LoopConfig:
    max_ticks: int = 1_000_000
    max_backend_time_s: float = 3600.0  # an episode of 20 actions takes minutes of simulated time
    stall_ticks: int = field(default_factory=lambda: _WATCHDOG["stall_ticks"])
    stall_wall_s: float = field(default_factory=lambda: _WATCHDOG["stall_wall_s"])

    def __post_init__(self):
        if self.max_ticks < 1 or not self.max_backend_time_s > 0:
            raise ConfigError("LoopConfig needs max_ticks >= 1 and max_backend_time_s > 0")
        if self.stall_ticks < 1 or not self.stall_wall_s > 0:
            raise ConfigError("LoopConfig needs stall_ticks >= 1 and stall_wall_s > 0")


@dataclass(frozen=True)
class LoopResult:
    status: str  # "SUCCESS", "FAILURE", "INTERRUPTED", "TICK_LIMIT", "TIME_LIMIT", "HUNG" or "ERROR"
    ticks: int
    backend_time_s: float  # backend clock spent by the loop
    wall_time_s: float
    reason: str = ""  # HUNG / ERROR: why (also on the blackboard's failure reason)

    @property
    def interrupted(self) -> bool:
        return self.status == "INTERRUPTED"


def halt(tree: py_trees.trees.BehaviourTree, backend) -> list[str]:
    """Stop everything that moves. Returns the problems met (never raises: it runs on Ctrl-C)."""
    problems = []
    # A second Ctrl-C or SIGTERM must not cut this short (signals can be set in the main thread only).
    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        try:
            tree.root.stop(Status.INVALID)
        except Exception as e:  # noqa: BLE001 - report and go on stopping the arms
            problems.append(f"stopping the tree: {e}")
        for action, fn in [("stop", backend.stop)] + [(f"open {a} gripper", lambda a=a: backend.open_gripper(a))
                                                      for a in ARMS]:
            try:
                fn()
            except Exception as e:  # noqa: BLE001
                problems.append(f"{action}: {e}")
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    return problems


def _fail(reason: str) -> None:
    py_trees.blackboard.Blackboard.set(FAILURE_REASON_KEY, reason)


def run_loop(tree: py_trees.trees.BehaviourTree, backend, config: LoopConfig = LoopConfig(),
             on_tick: Callable[[py_trees.trees.BehaviourTree], None] | None = None) -> LoopResult:
    """Tick ``tree`` until it succeeds or fails, a limit is hit, the watchdog trips, or Ctrl-C.
    A ``FabricFoldError`` out of a tick (not a ``ConfigError``) ends it as ERROR; any other
    exception halts the robot and propagates."""
    wall0, t0 = time.perf_counter(), float(backend.time_s())
    ticks = 0
    status, reason = None, ""
    still_since_tick, still_since_wall, still_at = 0, wall0, t0  # the watchdog's last progress
    try:
        while status is None:
            tree.tick()
            ticks += 1
            if on_tick is not None:
                on_tick(tree)
            now = float(backend.time_s())
            if now != still_at:
                still_since_tick, still_since_wall, still_at = ticks, time.perf_counter(), now
            if tree.root.status in (Status.SUCCESS, Status.FAILURE):
                status = tree.root.status.name
            elif ticks >= config.max_ticks:
                status = "TICK_LIMIT"
            elif now - t0 >= config.max_backend_time_s:
                status = "TIME_LIMIT"
            elif (ticks - still_since_tick >= config.stall_ticks
                  and time.perf_counter() - still_since_wall >= config.stall_wall_s):
                status = "HUNG"
                reason = (f"hung: no progress, the backend clock stood at {now:.3f} s for "
                          f"{ticks - still_since_tick} ticks and {time.perf_counter() - still_since_wall:.1f} s "
                          f"of wall time")
    except KeyboardInterrupt:
        halt(tree, backend)
        status = "INTERRUPTED"
    except ConfigError:
        halt(tree, backend)
        raise
    except FabricFoldError as e:
        problems = halt(tree, backend)
        status = "ERROR"
        reason = f"error: {type(e).__name__}: {e}" + (f" (halting: {'; '.join(problems)})" if problems else "")
    except BaseException:
        halt(tree, backend)
        raise
    if status in ("TICK_LIMIT", "TIME_LIMIT", "HUNG"):
        halt(tree, backend)
    if reason:
        _fail(reason)
    return LoopResult(status, ticks, float(backend.time_s()) - t0, time.perf_counter() - wall0, reason)
