"""Observe captures again after a stale or bad frame (trees.observe.ObserveConfig), waiting backend
time between tries one control period per tick, and fails with a reason that names the fault only
after ``max_captures`` unusable captures in a row."""
from collections import deque
from dataclasses import replace

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from fakes import FakeBackend, FakeCoverage, FakeDetector, FakeMasker, FakeWorld
from kinematics.errors import ConfigError
from trees.keys import FAILURE_REASON_KEY, OBS_COUNT_KEY, OBS_FRAME_KEY
from trees.observe import OBS_FRAME_FAULTS_KEY, FrameFaultKind, Observe, ObserveConfig


class ScriptedCamera(FakeBackend):
    """The fake cell with a camera that follows a script, one word per capture: "fresh", "stale"
    (the previous capture again, its old timestamp included), "frozen" (the previous capture's
    pixels under a new timestamp), "nan", "zero" (no depth), "empty" (a bare table); and a hold
    that ends after its duration."""

    def __init__(self, world: FakeWorld, *script: str):
        super().__init__(world)
        self.script = deque(script)
        self.frames = []
        self.holds = []
        self._hold_until = None

    def capture(self, camera: str = "overhead"):
        word = self.script.popleft() if self.script else "fresh"
        frame = super().capture(camera)
        frame.rgb[0, 0, 1] = len(self.frames) + 1  # sensor noise: no two live frames are the same
        if word == "stale":
            frame = self.frames[-1]
        elif word == "frozen":
            frame = replace(self.frames[-1], time_s=self.world.time_s)
        elif word == "nan":
            frame = replace(frame, depth_m=np.full_like(frame.depth_m, np.nan))
        elif word == "zero":
            frame = replace(frame, depth_m=np.zeros_like(frame.depth_m))
        elif word == "empty":
            frame = replace(frame, rgb=np.zeros_like(frame.rgb))
        self.frames.append(frame)
        return frame

    def hold(self, duration_s: float, until_settled: bool = True) -> None:
        self.holds.append((self.world.time_s, duration_s, until_settled))
        self._hold_until = self.world.time_s + duration_s

    def step(self) -> bool:
        self.world.time_s += self.control_period_s
        if self._hold_until is not None and self.world.time_s >= self._hold_until - 1e-9:
            self._hold_until = None
        return self.busy

    @property
    def busy(self) -> bool:
        return self._hold_until is not None

    def stop(self) -> None:
        self._hold_until = None
        self.stopped += 1


def observer(world, backend, config=None):
    leaf = Observe("observe", "tshirt", FakeMasker(), FakeDetector(world), config=config)
    tree = py_trees.trees.BehaviourTree(leaf)
    tree.setup(timeout=5, backend=backend, coverage=FakeCoverage(world))
    return tree, leaf


def observe(tree, leaf, max_ticks=500):
    """One observation: tick until the leaf ends; returns (status, ticks)."""
    for n in range(1, max_ticks + 1):
        tree.tick()
        if leaf.status != Status.RUNNING:
            return leaf.status, n
    raise AssertionError("Observe still RUNNING")


def bb(key):
    return py_trees.blackboard.Blackboard.get(key)


def after_a_motion(world, *script):
    """A backend whose first capture was accepted, then a skill moved for 1 s of backend time."""
    backend = ScriptedCamera(world, "fresh", *script)
    tree, leaf = observer(world, backend)
    assert observe(tree, leaf) == (Status.SUCCESS, 1)
    world.time_s += 1.0
    return backend, tree, leaf


def test_a_stale_frame_then_a_fresh_one_recovers():
    world = FakeWorld()
    backend, tree, leaf = after_a_motion(world, "stale", "fresh")
    first = bb(OBS_FRAME_KEY)
    status, ticks = observe(tree, leaf)
    assert status == Status.SUCCESS
    assert [f.kind for f in leaf.faults] == [FrameFaultKind.STALE_TIMESTAMP]
    assert [f.kind for f in bb(OBS_FRAME_FAULTS_KEY)] == [FrameFaultKind.STALE_TIMESTAMP]
    assert bb(OBS_FRAME_KEY) is backend.frames[-1] and bb(OBS_FRAME_KEY).time_s > first.time_s
    assert bb(OBS_COUNT_KEY) == 2  # the stale capture is not an observation
    # the wait is backend time, stepped one control period per tick, not a blocking loop
    wait = ObserveConfig().retry_wait_s
    assert [h[1:] for h in backend.holds] == [(wait, False)]
    assert ticks == pytest.approx(1 + wait / backend.control_period_s, abs=1)


def test_three_stale_frames_fail_with_the_reason():
    world = FakeWorld()
    backend, tree, leaf = after_a_motion(world, "stale", "stale", "stale", "fresh")
    status, _ = observe(tree, leaf)
    assert status == Status.FAILURE
    assert [f.kind for f in leaf.faults] == [FrameFaultKind.STALE_TIMESTAMP] * 3
    assert len(backend.frames) == 4  # the first observation's capture and three tries, no more
    reason = bb(FAILURE_REASON_KEY)
    assert reason.startswith("observe: stale frame: overhead image unchanged since t=0.000 s")
    assert "3 captures in a row" in reason
    assert not backend.busy


@pytest.mark.parametrize("word,kind,words", [
    ("nan", FrameFaultKind.INVALID_DEPTH, "bad frame: 100% of depth is NaN"),
    ("zero", FrameFaultKind.INVALID_DEPTH, "bad frame: 100% of depth is zero"),
    ("empty", FrameFaultKind.EMPTY_MASK, "bad frame: the fabric mask is empty"),
])
def test_a_bad_frame_then_a_good_one_recovers(word, kind, words):
    world = FakeWorld()
    backend = ScriptedCamera(world, word, "fresh")
    tree, leaf = observer(world, backend)
    status, _ = observe(tree, leaf)
    assert status == Status.SUCCESS
    assert [f.kind for f in leaf.faults] == [kind] and leaf.faults[0].reason.startswith(words)
    assert bb(OBS_FRAME_KEY) is backend.frames[-1] and len(backend.holds) == 1


def test_bad_frames_in_a_row_fail_naming_the_last():
    world = FakeWorld()
    backend = ScriptedCamera(world, "empty", "nan", "nan")
    tree, leaf = observer(world, backend)
    assert observe(tree, leaf)[0] == Status.FAILURE
    assert [f.kind for f in leaf.faults] == [FrameFaultKind.EMPTY_MASK] + [FrameFaultKind.INVALID_DEPTH] * 2
    assert "bad frame: 100% of depth is NaN" in bb(FAILURE_REASON_KEY)
    assert len(backend.holds) == 2  # no wait after the last try


def test_the_same_frame_while_the_clock_stands_still_is_not_stale():
    # Two observations with nothing in between (the fold sequence's first observation right after
    # the unfold loop's last): the camera cannot have anything newer to show.
    world = FakeWorld()
    backend = ScriptedCamera(world, "fresh", "stale")
    tree, leaf = observer(world, backend)
    assert observe(tree, leaf) == (Status.SUCCESS, 1)
    assert observe(tree, leaf) == (Status.SUCCESS, 1)
    assert leaf.faults == () and backend.holds == []


def test_identical_pixels_count_as_stale_only_when_asked():
    world = FakeWorld()
    backend = ScriptedCamera(world, "fresh", "frozen", "fresh")
    tree, leaf = observer(world, backend, ObserveConfig(stale_if_identical_pixels=True))
    assert observe(tree, leaf)[0] == Status.SUCCESS
    world.time_s += 1.0
    assert observe(tree, leaf)[0] == Status.SUCCESS
    assert [f.kind for f in leaf.faults] == [FrameFaultKind.STALE_PIXELS]
    assert "pixel-identical to the one at t=0.000 s" in leaf.faults[0].reason

    # by default a noise-free renderer's unchanged scene is taken as it is
    py_trees.blackboard.Blackboard.clear()
    world = FakeWorld()
    backend = ScriptedCamera(world, "fresh", "frozen")
    tree, leaf = observer(world, backend)
    observe(tree, leaf)
    world.time_s += 1.0
    assert observe(tree, leaf) == (Status.SUCCESS, 1) and leaf.faults == ()


def test_an_interrupted_wait_ends_the_hold():
    world = FakeWorld()
    backend = ScriptedCamera(world, "nan")
    tree, leaf = observer(world, backend)
    tree.tick()
    tree.tick()
    assert leaf.status == Status.RUNNING and backend.busy
    leaf.stop(Status.INVALID)
    assert not backend.busy and backend.stopped == 1


def test_config_from_setup_and_its_checks():
    world = FakeWorld()
    backend = ScriptedCamera(world, "nan", "fresh")
    leaf = Observe("observe", "tshirt", FakeMasker(), FakeDetector(world))
    tree = py_trees.trees.BehaviourTree(leaf)
    tree.setup(timeout=5, backend=backend, coverage=FakeCoverage(world), observe_config=ObserveConfig(max_captures=1))
    assert observe(tree, leaf)[0] == Status.FAILURE and "1 capture in a row" in bb(FAILURE_REASON_KEY)
    for bad in ({"max_captures": 0}, {"retry_wait_s": -1.0}, {"max_invalid_depth_fraction": 1.0}):
        with pytest.raises(ConfigError):
            ObserveConfig(**bad)
