"""The Observe leaf: capture -> fabric mask -> coverage (Eq. 1) -> keypoints, onto the blackboard.

Perception is injected (a masker, a coverage estimator, a keypoint detector) so that the same tree
runs the geometric baselines, the learned nets, or scripted fakes in tests.

A capture the leaf cannot use is captured again (``ObserveConfig``):

- a *stale* frame: the backend clock has moved past the previous capture's timestamp but the
  frame's timestamp has not (``stale_if_not_newer``) or, with ``stale_if_identical_pixels``, its
  pixels equal the previous capture's although the clock moved. The previous capture is this
  observation's last try, else the frame the last observation accepted (``/observation/frame``);
  while the clock stands still nothing can have changed, so the same frame again is not stale;
- a *bad* frame: more of the depth NaN or zero than ``max_invalid_depth_fraction``, the masker
  rejecting it (``PerceptionError``), or an empty mask.

Between tries the leaf holds the arms still for ``retry_wait_s`` of backend time, one control
period per tick (RUNNING meanwhile), so that the camera can deliver a new frame. After
``max_captures`` unusable captures in a row it fails with a reason that names the last fault. The
faults an observation met, ``FrameFault`` records, go to ``/observation/frame_faults`` (empty when
the first capture was good), so that the trace keeps the ones a later capture recovered from.

A usable capture whose mask runs into the image border (``view_cut_min_px`` mask pixels or more
on a border row or column) shows only part of the cloth: the observation succeeds, and its
``perception.grasping.recentre.ViewCut`` goes to ``/observation/view_cut`` (None when the cloth lies
inside the view) for the tree to bring the cloth back (``trees.recentre``).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import py_trees
from py_trees.common import Access, Status

from kinematics.camera import RGBDFrame
from kinematics.errors import ConfigError, FabricFoldError, PerceptionError
from perception.grasping.recentre import view_cut
from perception.keypoints.base import KeypointDetector
from trees.config import check_fabric
from trees.keys import (FAILURE_REASON_KEY, OBS_COUNT_KEY, OBS_COVERAGE_KEY, OBS_FRAME_KEY, OBS_KEYPOINTS_KEY,
                        OBS_MASK_KEY, OBS_VIEW_CUT_KEY)

OBS_FRAME_FAULTS_KEY = "/observation/frame_faults"  # tuple[FrameFault, ...] the latest observation met
# OBS_VIEW_CUT_KEY ("/observation/view_cut", spelled in trees.keys): the latest observation's ViewCut or None


class Masker(Protocol):
    def mask(self, frame: RGBDFrame) -> np.ndarray: ...


class CoverageModel(Protocol):
    def coverage(self, mask: np.ndarray) -> float: ...


@dataclass(frozen=True)
class ObserveConfig:
    """When the Observe leaf captures again, and how often."""

    # One capture and two more: a repeated or spoilt frame from a working camera is a one-off and the
    # next is fine; three unusable in a row means the camera, or the scene (cloth out of view), is
    # wrong, and further tries would only put the failure off.
    max_captures: int = 3
    # Three frame periods of a 30 Hz camera: time for a new frame to arrive (a stale frame is one that
    # did not), and short next to a skill, which takes seconds.
    retry_wait_s: float = 0.1
    # Half the image: a depth stream that dropped out reads NaN or zero nearly everywhere, while a
    # working one's holes (edges, dark or shiny cloth) stay well below that. Fewer holes are the
    # masker's to judge by its own settings (MaskConfig.max_invalid_depth_fraction); its refusal is a
    # bad frame too.
    max_invalid_depth_fraction: float = 0.5
    # On: every backend here stamps a frame with its clock at the capture (sim.camera, the test
    # fakes; a repeated frame keeps its old stamp). A driver that leaves RGBDFrame.time_s unset
    # (0.0) must turn this off, or every frame after the first motion reads as stale.
    stale_if_not_newer: bool = True
    # Off: the dry-run's renderer and the test cells have no sensor noise, so a scene nothing touched
    # (a grasp that closed on nothing and went back) renders the same pixels later. A real camera's
    # noise makes two live frames differ; there identical pixels mean a frozen image, and this is
    # worth turning on.
    stale_if_identical_pixels: bool = False
    # A mask with this many pixels or more on one image border row or column is cut by the view;
    # fewer are an anti-aliased edge or a thread of the hem. ~1.6 cm of cloth edge on the dry-run's
    # overhead camera (1.2 m up, 615 px focal length). None: the cut is not looked for.
    view_cut_min_px: int | None = 8

    def __post_init__(self):
        if not (isinstance(self.max_captures, int) and self.max_captures >= 1):
            raise ConfigError(f"ObserveConfig.max_captures must be an int >= 1, got {self.max_captures!r}")
        if not (isinstance(self.retry_wait_s, (int, float)) and math.isfinite(self.retry_wait_s)
                and self.retry_wait_s >= 0):
            raise ConfigError(f"ObserveConfig.retry_wait_s must be finite and >= 0, got {self.retry_wait_s!r}")
        if not 0.0 <= self.max_invalid_depth_fraction < 1.0:
            raise ConfigError(f"ObserveConfig.max_invalid_depth_fraction must be in [0, 1), "
                              f"got {self.max_invalid_depth_fraction!r}")
        v = self.view_cut_min_px
        if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
            raise ConfigError(f"ObserveConfig.view_cut_min_px must be an int >= 1 or None, got {v!r}")


class FrameFaultKind(enum.Enum):
    STALE_TIMESTAMP = "stale timestamp"  # not newer than the previous capture, the clock having moved on
    STALE_PIXELS = "stale pixels"  # pixel-identical to the previous capture, the clock having moved on
    INVALID_DEPTH = "invalid depth"  # more NaN/zero depth than ObserveConfig.max_invalid_depth_fraction
    MASK_REJECTED = "mask rejected"  # the masker raised PerceptionError
    EMPTY_MASK = "empty mask"  # the masker returned no cloth pixel

    @property
    def stale(self) -> bool:
        return self in (FrameFaultKind.STALE_TIMESTAMP, FrameFaultKind.STALE_PIXELS)


@dataclass(frozen=True)
class FrameFault:
    """One unusable capture: what was wrong with it, and when (backend clock)."""

    kind: FrameFaultKind
    capture: int  # 1 = this observation's first capture
    time_s: float  # backend clock at the capture
    frame_time_s: float  # the frame's own timestamp
    reason: str  # for people: "stale frame: ...", "bad frame: ..."


class Observe(py_trees.behaviour.Behaviour):
    """One observation, in one tick unless a capture has to be repeated. FAILURE (with the reason
    on the blackboard) when perception fails, or when ``max_captures`` captures in a row were
    stale or bad. The backend, and the coverage estimator and the ``ObserveConfig`` unless given
    here, arrive through ``setup(backend=..., coverage=..., observe_config=...)``: Eq. 1's
    denominator belongs to the garment in the cell, and the camera's quirks to the cell too."""

    def __init__(self, name: str, fabric: str, masker: Masker, detector: KeypointDetector,
                 coverage: CoverageModel | None = None, camera: str = "overhead",
                 config: ObserveConfig | None = None):
        super().__init__(name=name)
        self.fabric = check_fabric(fabric)
        self.masker = masker
        self.coverage_model = coverage
        self.detector = detector
        self.camera = camera
        self.config = config
        self.backend = None
        self.listener = None
        self.faults: tuple[FrameFault, ...] = ()  # the latest observation's, as on the blackboard
        self._previous: RGBDFrame | None = None  # this observation's last capture
        self._first_try_s = 0.0
        self._waiting = False  # between tries
        self._holding = False  # the wait is this leaf's own hold
        self._wait_until_s = 0.0
        self.bb = self.attach_blackboard_client(name=name)
        for key in (OBS_FRAME_KEY, OBS_MASK_KEY, OBS_COVERAGE_KEY, OBS_KEYPOINTS_KEY, OBS_COUNT_KEY,
                    FAILURE_REASON_KEY, OBS_FRAME_FAULTS_KEY, OBS_VIEW_CUT_KEY):
            self.bb.register_key(key, access=Access.WRITE)

    def setup(self, **kwargs) -> None:
        if kwargs.get("backend") is None:
            raise FabricFoldError(f"{self.name}: setup() needs backend=<RobotBackend>")
        self.backend = kwargs["backend"]
        # Optional: called as listener(count, frame, mask, coverage, keypoints) after every
        # observation, so a reporter sees each one even when two happen within one tick.
        self.listener = kwargs.get("observation_listener")
        if self.coverage_model is None:
            if kwargs.get("coverage") is None:
                raise FabricFoldError(f"{self.name}: setup() needs coverage=<estimator with coverage(mask)>")
            self.coverage_model = kwargs["coverage"]
        if self.config is None:
            config = kwargs.get("observe_config") or ObserveConfig()
            if not isinstance(config, ObserveConfig):
                raise ConfigError(f"{self.name}: observe_config must be an ObserveConfig, got {type(config).__name__}")
            self.config = config

    def initialise(self) -> None:
        self.faults = ()
        self._previous = None
        self._waiting = self._holding = False

    def update(self) -> Status:
        if self.backend is None:
            raise FabricFoldError(f"{self.name}: ticked before setup(backend=...)")
        try:
            if self._waiting and not self._wait_over():
                return Status.RUNNING
            clock = float(self.backend.time_s())
            frame = self.backend.capture(self.camera)
            if not self.faults:
                self._first_try_s = clock
            mask = None
            fault = self._stale(frame, clock) or self._bad_depth(frame)
            if fault is None:
                try:
                    mask = np.asarray(self.masker.mask(frame), dtype=bool)
                except PerceptionError as e:
                    fault = FrameFaultKind.MASK_REJECTED, f"bad frame: {e}"
                else:
                    if not mask.any():
                        fault = FrameFaultKind.EMPTY_MASK, "bad frame: the fabric mask is empty"
            self._previous = frame
            if fault is not None:
                return self._reject(FrameFault(fault[0], len(self.faults) + 1, clock, float(frame.time_s), fault[1]))
            coverage = float(self.coverage_model.coverage(mask))
            keypoints = self.detector.detect(frame, mask, self.fabric)
            min_px = self.config.view_cut_min_px
            cut = None if min_px is None else view_cut(mask, min_px)
        except FabricFoldError as e:
            return self._failed(f"{self.name}: {e}")
        self.bb.set(OBS_FRAME_FAULTS_KEY, self.faults)
        self.bb.set(OBS_VIEW_CUT_KEY, cut)
        self.bb.set(OBS_FRAME_KEY, frame)
        self.bb.set(OBS_MASK_KEY, mask)
        self.bb.set(OBS_COVERAGE_KEY, coverage)
        self.bb.set(OBS_KEYPOINTS_KEY, keypoints)
        count = self.bb.get(OBS_COUNT_KEY) if self.bb.exists(OBS_COUNT_KEY) else 0
        self.bb.set(OBS_COUNT_KEY, count + 1)
        if self.listener is not None:
            self.listener(count + 1, frame, mask, coverage, keypoints)
        self.feedback_message = f"coverage {coverage:.3f}, keypoints {', '.join(keypoints.detected) or 'none'}"
        if self.faults:
            self.feedback_message += f" (capture {len(self.faults) + 1}, after {self.faults[-1].reason})"
        if cut is not None:
            self.feedback_message += f"; cloth out of view: {cut.reason}"
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._holding and self.backend is not None:
            self.backend.stop()  # interrupted mid-wait: the hold is this leaf's to end
        self._waiting = self._holding = False

    def _wait_over(self) -> bool:
        """Step the backend once toward the end of the wait; True once the wait is over."""
        b = self.backend
        if b.busy and float(b.time_s()) < self._wait_until_s - 1e-9:
            b.step()
            if b.busy and float(b.time_s()) < self._wait_until_s - 1e-9:
                return False
        if self._holding and b.busy:
            b.stop()  # a backend whose hold outlasts the duration asked for
        self._waiting = self._holding = False
        return True

    # ---- judging a capture ------------------------------------------------------------------------
    def _reference(self) -> RGBDFrame | None:
        if self._previous is not None:
            return self._previous
        ref = self.bb.get(OBS_FRAME_KEY) if self.bb.exists(OBS_FRAME_KEY) else None
        return ref if isinstance(ref, RGBDFrame) else None

    def _stale(self, frame: RGBDFrame, clock: float) -> tuple[FrameFaultKind, str] | None:
        ref = self._reference()
        if ref is None or not clock > float(ref.time_s):
            return None
        since = float(ref.time_s)
        if self.config.stale_if_not_newer and float(frame.time_s) <= since:
            return (FrameFaultKind.STALE_TIMESTAMP,
                    f"stale frame: {self.camera} image unchanged since t={since:.3f} s "
                    f"(its timestamp {float(frame.time_s):.3f} s, backend clock {clock:.3f} s)")
        if (self.config.stale_if_identical_pixels and ref.rgb.shape == frame.rgb.shape
                and np.array_equal(ref.rgb, frame.rgb) and np.array_equal(ref.depth_m, frame.depth_m, equal_nan=True)):
            return (FrameFaultKind.STALE_PIXELS,
                    f"stale frame: {self.camera} image pixel-identical to the one at t={since:.3f} s "
                    f"(backend clock {clock:.3f} s)")
        return None

    def _bad_depth(self, frame: RGBDFrame) -> tuple[FrameFaultKind, str] | None:
        depth = np.asarray(frame.depth_m, dtype=float)
        if depth.size == 0:
            return FrameFaultKind.INVALID_DEPTH, "bad frame: the depth image is empty"
        nan = ~np.isfinite(depth)
        zero = ~nan & (depth <= 0)
        invalid = float(np.mean(nan | zero))
        if invalid <= self.config.max_invalid_depth_fraction:
            return None
        f_nan, f_zero = float(nan.mean()), float(zero.mean())
        if f_zero == 0:
            what = f"{f_nan:.0%} of depth is NaN"
        elif f_nan == 0:
            what = f"{f_zero:.0%} of depth is zero"
        else:
            what = f"{invalid:.0%} of depth is NaN or zero ({f_nan:.0%} NaN, {f_zero:.0%} zero)"
        return (FrameFaultKind.INVALID_DEPTH,
                f"bad frame: {what} (ObserveConfig.max_invalid_depth_fraction "
                f"{self.config.max_invalid_depth_fraction:.0%})")

    # ---- outcomes -----------------------------------------------------------------------------
    def _reject(self, fault: FrameFault) -> Status:
        self.faults = self.faults + (fault,)
        self.bb.set(OBS_FRAME_FAULTS_KEY, self.faults)
        n = len(self.faults)
        if n >= self.config.max_captures:
            span = fault.time_s - self._first_try_s
            return self._failed(f"{self.name}: {fault.reason}; {n} capture{'s' if n > 1 else ''} in a row "
                                f"unusable over {span:.2f} s")
        self._wait_until_s = float(self.backend.time_s()) + self.config.retry_wait_s
        # Something else still moving (nothing should: no skill runs during an observation) is
        # stepped toward the end of the wait but not cancelled: it is not this leaf's.
        self._holding = self.config.retry_wait_s > 0 and not self.backend.busy
        if self._holding:
            self.backend.hold(self.config.retry_wait_s, until_settled=False)
        self._waiting = True
        self.feedback_message = f"capture {n} unusable ({fault.reason}); capturing again"
        return Status.RUNNING

    def _failed(self, reason: str) -> Status:
        self._waiting = self._holding = False
        self.bb.set(FAILURE_REASON_KEY, reason)
        self.feedback_message = reason
        return Status.FAILURE
