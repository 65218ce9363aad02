"""``executive.run --rerun FILE.rrd``: the episode as a [Rerun](https://rerun.io) recording, on the
backend's clock (timeline ``sim_time``: simulated seconds in the dry-run).

What is recorded, by entity path:

| entity | archetype | when |
|---|---|---|
| ``world/cameras/<camera>`` | ``Transform3D`` + ``Pinhole`` (static) | first capture of that camera |
| ``world/cameras/<camera>/rgb``, ``.../depth`` | ``Image``, ``DepthImage`` | every observation (``overhead``, and ``front`` where the backend has it) and the final measurement (overhead RGB) |
| ``world/cameras/overhead/mask`` | ``SegmentationImage`` | every observation |
| ``world/cameras/overhead/keypoints`` | ``Points2D`` with labels | every observation |
| ``world/cameras/overhead/grasps/candidates``, ``.../chosen`` | ``Points2D`` + ``LineStrips2D`` | the policy's candidates when written; the attempt's parameters when it starts |
| ``world/arms/<arm>/tool_path`` | ``LineStrips3D`` | the tool frame's path since the last observation, as it grows |
| ``joints/<arm>`` | ``Scalars``, one named series per joint | every tick the joints moved |
| ``plots/coverage`` | ``Scalars`` | every observation and the final measurement |
| ``tree/status`` | ``TextLog`` | every node's status change |
| ``tree/attempts`` | ``TextLog`` | every attempt the action log records |
| ``tree/observations`` | ``TextLog`` | every observation, with its coverage |

``rerun FILE.rrd`` replays it. rerun-sdk is optional (the ``rerun`` extra) and imported by
``check_target`` and ``RerunRecorder`` only: a run without ``--rerun`` gets ``NullRecorder``.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
import py_trees
from py_trees.common import Status

from executive.progress import describe_params
from kinematics.errors import ConfigError, FabricFoldError
from skills.backend import ARMS
from skills.params import FoldParams, LineGraspParams, PickPlaceParams
from trees.grasps import to_skill_params
from trees.keys import ACTION_LOG_KEY, ATTEMPT_KEY, CANDIDATES_KEY

TIMELINE = "sim_time"
APPLICATION_ID = "fabricfold"
JOINT_NAMES = tuple(f"joint_{i}" for i in range(1, 8))  # the Gen3's, per arm
OVERHEAD = "overhead"
FRONT = "front"
# Closer than this to the path's last point adds nothing one can see, and re-logging a strip per
# control step would make the file grow with the square of an action's length.
_PATH_STEP_M = 0.002
_JOINT_STILL_RAD = 1e-6

# RGB: report.html's keypoint, pick and line colours, so that the two read alike
_KEYPOINT = (255, 220, 0)
_HIDDEN = (160, 160, 160)
_CANDIDATE = (255, 140, 0)
_CHOSEN = (0, 170, 60)
_TOOL = {"left": (230, 60, 60), "right": (60, 110, 230)}
# The rerun-sdk names used here; an older rerun-sdk lacks some (0.23 brought set_time(duration=) and
# Scalars), and finding that out mid-episode would cost the run.
_API = ("RecordingStream", "Scalars", "SeriesLines", "TextLog", "Points2D", "LineStrips2D", "LineStrips3D",
        "Image", "DepthImage", "SegmentationImage", "Pinhole", "Transform3D", "AnnotationContext", "Clear",
        "ViewCoordinates")


class EpisodeRecorder(Protocol):
    """What ``executive.episode`` feeds after every observation and tick; a context manager so that
    the file is closed however the episode ends."""

    def on_observation(self, count: int, frame, mask, coverage: float, keypoints) -> None: ...

    def on_tick(self, tree: py_trees.trees.BehaviourTree) -> None: ...

    def finish(self, coverage: float | None, rgb: np.ndarray | None) -> None: ...

    def __enter__(self) -> EpisodeRecorder: ...

    def __exit__(self, *exc) -> None: ...


class NullRecorder:
    """No ``--rerun``: records nothing, imports nothing."""

    def on_observation(self, count, frame, mask, coverage, keypoints) -> None:
        pass

    def on_tick(self, tree) -> None:
        pass

    def finish(self, coverage, rgb) -> None:
        pass

    def __enter__(self) -> NullRecorder:
        return self

    def __exit__(self, *exc) -> None:
        pass


def _import_rerun():
    try:
        import rerun
    except ImportError:
        raise ConfigError("--rerun needs rerun-sdk, which is not installed "
                          "(pip install -e '.[rerun]')") from None
    missing = [name for name in _API if not hasattr(rerun, name)]
    if missing:
        raise ConfigError(f"--rerun needs a newer rerun-sdk than {getattr(rerun, '__version__', '?')} "
                          f"(no {', '.join(missing)}; pip install -e '.[rerun]')")
    return rerun


def check_target(path: Path) -> None:
    """``path`` must name a ``.rrd`` file that can be written (its folder is created) and rerun-sdk
    must import; raises ConfigError with one line otherwise. Run before the cell is built, which
    takes minutes."""
    shown = f"--rerun {str(path)!r}"
    if path.suffix != ".rrd":
        raise ConfigError(f"{shown} must name a .rrd file (a Rerun recording)")
    if path.is_dir():
        raise ConfigError(f"{shown} is a folder, not a file")
    if path.parent.exists() and not path.parent.is_dir():
        raise ConfigError(f"{shown}: {str(path.parent)!r} is a file, not a folder")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as e:  # ValueError: a NUL byte in the name
        raise ConfigError(f"{shown}: its folder cannot be created ({_why(e)})") from None
    probe = path.parent / f".write-test-{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise ConfigError(f"{shown}: its folder is not writable ({_why(e)})") from None
    if path.exists() and not os.access(path, os.W_OK):
        raise ConfigError(f"{shown} exists and is not writable")
    _import_rerun()


def _why(e: Exception) -> str:
    return getattr(e, "strerror", None) or str(e) or type(e).__name__


def recorder_for(path: Path | None, backend, dual_arm=None, name: str = "") -> EpisodeRecorder:
    """The recorder ``executive.run`` gets: ``NullRecorder`` without ``--rerun``."""
    if path is None:
        return NullRecorder()
    return RerunRecorder(path, backend, dual_arm, name)


# ---------------------------------------------------------------------------------------------------
# geometry on the overhead image


def _line_across(center, angle_rad: float, width: int, height: int) -> list | None:
    """The image's chord through ``center`` at ``angle_rad``: a grasp with no width takes the cloth
    mask's extremes on that line, which only the skill finds."""
    d = np.array([math.cos(angle_rad), math.sin(angle_rad)])
    reach = 2.0 * (width + height)
    a, b = np.asarray(center) - reach * d, np.asarray(center) + reach * d
    ok, a, b = cv2.clipLine((0, 0, width, height), tuple(map(int, np.round(a))), tuple(map(int, np.round(b))))
    return [list(a), list(b)] if ok else None


def grasp_shapes(params, width: int, height: int) -> tuple[list, list]:
    """(grasp points, line strips) in pixels for a skill's parameters: pick to place, the fling or
    drag line between its two grasps, the drag to its target."""
    if isinstance(params, PickPlaceParams):
        return [list(params.pick_px)], [[list(params.pick_px), list(params.place_px)]]
    if isinstance(params, FoldParams):
        return ([list(p) for p in params.picks_px],
                [[list(p), list(q)] for p, q in zip(params.picks_px, params.places_px)])
    if isinstance(params, LineGraspParams):
        c = np.asarray(params.center_px, dtype=float)
        if params.width_px is None:
            points, chord, drag_from = [list(c)], _line_across(c, params.angle_rad, width, height), c
            strips = [chord] if chord is not None else []
        else:
            d = 0.5 * params.width_px * np.array([math.cos(params.angle_rad), math.sin(params.angle_rad)])
            points = [list(c - d), list(c + d)]
            strips, drag_from = [points], c + d  # the first grasp pins, the second is dragged
        if params.drag_to_px is not None:
            strips.append([list(drag_from), list(params.drag_to_px)])
        return points, strips
    return [], []


# ---------------------------------------------------------------------------------------------------
# the recorder


class RerunRecorder:
    """Writes one episode to ``path`` (``RecordingStream.save``: streamed to the file as it runs)."""

    def __init__(self, path: Path, backend, dual_arm=None, name: str = ""):
        self.rr = _import_rerun()
        self.backend = backend
        self.dual_arm = dual_arm  # kinematics.dual_arm.DualArm for the tool paths; None: no paths
        self.rec = self.rr.RecordingStream(APPLICATION_ID)
        try:
            self.rec.save(path)
        except RuntimeError as e:
            raise ConfigError(f"--rerun {str(path)!r} cannot be written ({e})") from None
        if name:
            self.rec.send_recording_name(name)
        self._static()
        self._cameras: set[str] = set()
        self._has_front = True
        self._statuses: dict = {}
        self._nodes: list = []
        self._joints: np.ndarray | None = None
        self._paths: dict[str, list] = {arm: [] for arm in ARMS}
        self._candidates = None
        self._attempt = None
        self._records = 0

    def _static(self) -> None:
        rr = self.rr
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.rec.log(f"world/cameras/{OVERHEAD}/mask", rr.AnnotationContext(
            [(0, "table", (0, 0, 0, 0)), (1, "fabric", (255, 0, 255, 110))]), static=True)
        for arm in ARMS:
            self.rec.log(f"joints/{arm}", rr.SeriesLines(names=[f"{arm} {j}" for j in JOINT_NAMES]), static=True)
        self.rec.log("plots/coverage", rr.SeriesLines(names=["coverage (Eq. 1)"]), static=True)

    def _now(self) -> None:
        self.rec.set_time(TIMELINE, duration=float(self.backend.time_s()))

    # ---- observations ------------------------------------------------------------------------
    def on_observation(self, count, frame, mask, coverage, keypoints) -> None:
        rr = self.rr
        self._now()
        base = f"world/cameras/{OVERHEAD}"
        self._log_frame(OVERHEAD, frame)
        self.rec.log(f"{base}/mask", rr.SegmentationImage(np.asarray(mask, dtype=np.uint8)))
        if keypoints is not None:
            self._log_keypoints(f"{base}/keypoints", keypoints)
        # The last observation's grasps belong to the cloth as it lay then.
        for kind in ("candidates", "chosen"):
            self.rec.log(f"{base}/grasps/{kind}", rr.Clear.flat())
        self.rec.log("plots/coverage", rr.Scalars(float(coverage)))
        self.rec.log("tree/observations", rr.TextLog(f"observation {count}: coverage {coverage:.3f}"))
        self._log_front()
        self._paths = {arm: [] for arm in ARMS}  # one path per action

    def _log_frame(self, camera: str, frame) -> None:
        base = f"world/cameras/{camera}"
        if camera not in self._cameras:
            self._log_camera(base, frame.camera)
            self._cameras.add(camera)
        self.rec.log(f"{base}/rgb", self.rr.Image(frame.rgb))
        self.rec.log(f"{base}/depth", self.rr.DepthImage(np.asarray(frame.depth_m, dtype=np.float32), meter=1.0))

    def _log_camera(self, entity: str, camera) -> None:
        rr = self.rr
        pose = np.asarray(camera.world_from_camera, dtype=float)
        self.rec.log(entity, rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]), static=True)
        self.rec.log(entity, rr.Pinhole(image_from_camera=camera.K, resolution=[camera.width_px, camera.height_px],
                                        camera_xyz=rr.ViewCoordinates.RDF), static=True)

    def _log_front(self) -> None:
        if not self._has_front:
            return
        try:
            frame = self.backend.capture(FRONT)
        except FabricFoldError:  # the backend has no front camera: a real cell may not
            self._has_front = False
            return
        self._log_frame(FRONT, frame)

    def _log_keypoints(self, entity: str, keypoints) -> None:
        kps = list(keypoints.keypoints)
        if not kps:
            return
        self.rec.log(entity, self.rr.Points2D(
            [k.uv_px for k in kps], labels=[k.name if k.visible else f"{k.name} (not detected)" for k in kps],
            colors=[_KEYPOINT if k.visible else _HIDDEN for k in kps], radii=4.0, show_labels=True))

    # ---- ticks -------------------------------------------------------------------------------
    def on_tick(self, tree) -> None:
        self._now()
        self._log_statuses(tree)
        self._log_joints()
        storage = py_trees.blackboard.Blackboard.storage
        self._log_candidates(storage.get(CANDIDATES_KEY))
        self._log_attempt(storage.get(ATTEMPT_KEY))
        self._log_records(storage.get(ACTION_LOG_KEY) or ())

    def _log_statuses(self, tree) -> None:
        if not self._nodes:
            self._nodes = list(tree.root.iterate())
        for node in self._nodes:
            # A node not ticked yet is INVALID: only what the tick changed is news.
            if self._statuses.get(node.id, Status.INVALID) != node.status:
                self._statuses[node.id] = node.status
                level = "WARN" if node.status.name == "FAILURE" else "INFO"
                self.rec.log("tree/status", self.rr.TextLog(f"{node.name}: {node.status.name}", level=level))

    def _log_joints(self) -> None:
        q = np.asarray(self.backend.joint_positions_rad(), dtype=float)
        if self._joints is not None and np.allclose(q, self._joints, rtol=0.0, atol=_JOINT_STILL_RAD):
            return
        self._joints = q
        n = len(JOINT_NAMES)
        for k, arm in enumerate(ARMS):
            q7 = q[k * n:(k + 1) * n]
            self.rec.log(f"joints/{arm}", self.rr.Scalars(q7))
            if self.dual_arm is not None:
                self._extend_path(arm, self.dual_arm.tool_positions_m(arm, q7[None, :])[0])

    def _extend_path(self, arm: str, p: np.ndarray) -> None:
        path = self._paths[arm]
        if path and np.linalg.norm(p - path[-1]) < _PATH_STEP_M:
            return
        path.append(p)
        if len(path) >= 2:
            self.rec.log(f"world/arms/{arm}/tool_path", self.rr.LineStrips3D([np.asarray(path)], colors=[_TOOL[arm]],
                                                                            radii=0.004))

    def _image_size(self) -> tuple[int, int]:
        cam = self.backend.camera(OVERHEAD)
        return cam.width_px, cam.height_px

    def _log_candidates(self, candidates) -> None:
        if candidates is self._candidates:
            return
        self._candidates = candidates
        entity = f"world/cameras/{OVERHEAD}/grasps/candidates"
        if not candidates:
            self.rec.log(entity, self.rr.Clear.flat())
            return
        w, h = self._image_size()
        centres, labels, strips = [], [], []
        for i, action in enumerate(candidates, 1):
            centres.append(list(action.center_px))
            labels.append(f"{i}: {action.primitive} {action.value:.2f}" + (f" ({action.source})" if action.source else ""))
            try:
                strips += grasp_shapes(to_skill_params(action), w, h)[1]
            except FabricFoldError:  # a pick & place with no place distance: its centre only
                pass
        self.rec.log(entity, self.rr.Points2D(centres, labels=labels, colors=_CANDIDATE, radii=3.0),
                     self.rr.LineStrips2D(strips, colors=_CANDIDATE, radii=1.0))

    def _log_attempt(self, attempt) -> None:
        if attempt is None or attempt is self._attempt:
            return
        self._attempt = attempt
        points, strips = grasp_shapes(attempt.params, *self._image_size())
        label = f"{attempt.primitive} {attempt.label}".strip()
        self.rec.log(f"world/cameras/{OVERHEAD}/grasps/chosen",
                     self.rr.Points2D(points, labels=[label] * len(points), colors=_CHOSEN, radii=5.0),
                     self.rr.LineStrips2D(strips, colors=_CHOSEN, radii=2.0))

    def _log_records(self, log) -> None:
        for rec in log[self._records:]:
            outcome = "ok" if rec.success else f"FAILED ({rec.reason})"
            kind = "action" if rec.executed else "refused"
            self.rec.log("tree/attempts", self.rr.TextLog(
                f"{kind} {rec.index} [{rec.phase}] {rec.primitive} {describe_params(rec.params)}: {outcome}",
                level="INFO" if rec.success else "WARN"))
        self._records = len(log)

    # ---- the end -----------------------------------------------------------------------------
    def finish(self, coverage: float | None, rgb: np.ndarray | None) -> None:
        """The final measurement (either is None when it failed)."""
        self._now()
        if rgb is not None:
            self.rec.log(f"world/cameras/{OVERHEAD}/rgb", self.rr.Image(rgb))
        if coverage is not None:
            self.rec.log("plots/coverage", self.rr.Scalars(float(coverage)))

    def __enter__(self) -> RerunRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.rec.flush()
        self.rec.disconnect()
