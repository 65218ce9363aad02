"""The tick loop. Time is the backend's: a skill leaf advances the backend one control period per
tick (simulated seconds in the dry-run, the controller's clock on a real cell), and the loop's
limits are on that clock, not on the wall clock.

Ctrl-C (KeyboardInterrupt) stops the tree with INVALID, which makes a running skill leaf cancel its
motion and open the grippers; the loop then stops the backend and opens both grippers itself too
(a leaf may have been between phases), and reports ``interrupted``.
"""
from __future__ import annotations

import signal
import time
from dataclasses import dataclass
from typing import Callable

import py_trees
from py_trees.common import Status

from kinematics.errors import ConfigError
from skills.backend import ARMS


@dataclass(frozen=True)
class LoopConfig:
    max_ticks: int = 1_000_000
    max_backend_time_s: float = 3600.0  # an episode of 20 actions takes minutes of simulated time

    def __post_init__(self):
        if self.max_ticks < 1 or not self.max_backend_time_s > 0:
            raise ConfigError("LoopConfig needs max_ticks >= 1 and max_backend_time_s > 0")


@dataclass(frozen=True)
class LoopResult:
    status: str  # "SUCCESS", "FAILURE", "INTERRUPTED", "TICK_LIMIT" or "TIME_LIMIT"
    ticks: int
    backend_time_s: float  # backend clock spent by the loop
    wall_time_s: float

    @property
    def interrupted(self) -> bool:
        return self.status == "INTERRUPTED"


def halt(tree: py_trees.trees.BehaviourTree, backend) -> list[str]:
    """Stop everything that moves. Returns the problems met (never raises: it runs on Ctrl-C)."""
    problems = []
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not cut this short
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
        signal.signal(signal.SIGINT, previous)
    return problems


def run_loop(tree: py_trees.trees.BehaviourTree, backend, config: LoopConfig = LoopConfig(),
             on_tick: Callable[[py_trees.trees.BehaviourTree], None] | None = None) -> LoopResult:
    """Tick ``tree`` until it succeeds or fails, a limit is hit, or Ctrl-C. Any other exception
    halts the robot and propagates."""
    wall0, t0 = time.perf_counter(), float(backend.time_s())
    ticks = 0
    status = None
    try:
        while status is None:
            tree.tick()
            ticks += 1
            if on_tick is not None:
                on_tick(tree)
            if tree.root.status in (Status.SUCCESS, Status.FAILURE):
                status = tree.root.status.name
            elif ticks >= config.max_ticks:
                status = "TICK_LIMIT"
            elif float(backend.time_s()) - t0 >= config.max_backend_time_s:
                status = "TIME_LIMIT"
    except KeyboardInterrupt:
        halt(tree, backend)
        status = "INTERRUPTED"
    except BaseException:
        halt(tree, backend)
        raise
    if status in ("TICK_LIMIT", "TIME_LIMIT"):
        halt(tree, backend)
    return LoopResult(status, ticks, float(backend.time_s()) - t0, time.perf_counter() - wall0)
