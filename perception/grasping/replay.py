"""The on-disk replay file of self-supervised grasp samples.

A replay is a folder of JSON-lines files, one per writer (collector worker), so parallel workers
never share a file. Each line is one complete sample: the executed action's view (uint8, base64),
its address in the value maps, and the reward. A line is written, flushed and fsync'ed in one go,
so an interrupted collection leaves at most one truncated last line, which ``load`` skips (and
counts) instead of failing; ``done_episodes`` tells a restarted collector what to skip.
"""
from __future__ import annotations

import base64
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from kinematics.errors import ConfigError, PerceptionError
from perception.grasping.base import PRIMITIVES

SUFFIX = ".jsonl"


@dataclass(frozen=True)
class GraspSample:
    """One executed (or refused) action and what it did to the coverage."""

    episode: int
    step: int
    fabric: str
    seed: int
    primitive: str
    rotation: int
    scale: int
    x_px: int
    y_px: int
    view: np.ndarray  # (C, V, V) uint8: the executed view, channels as perception.grasping.action_maps
    reward: float  # Δcoverage / flat coverage (Eq. 1 coverage is already relative to the flat cloth)
    coverage_before: float
    coverage_after: float
    executed: bool  # the backend moved (False: the skill refused the plan, reward 0)
    skill_success: bool
    source: str  # "random" or "greedy"
    center_px: tuple[float, float]
    angle_rad: float
    width_px: float
    reason: str = ""

    def __post_init__(self):
        if self.primitive not in PRIMITIVES:
            raise PerceptionError(f"unknown primitive {self.primitive!r}")
        v = np.asarray(self.view)
        if v.ndim != 3 or v.dtype != np.uint8:
            raise PerceptionError(f"view must be uint8 (C, V, V), got {v.dtype} {v.shape}")
        if not (0 <= self.x_px < v.shape[2] and 0 <= self.y_px < v.shape[1]):
            raise PerceptionError(f"executed pixel ({self.x_px}, {self.y_px}) lies outside the {v.shape[1:]} view")
        if not np.isfinite(self.reward):
            raise PerceptionError(f"reward must be finite, got {self.reward}")

    def to_json(self) -> str:
        d = asdict(self)
        v = np.ascontiguousarray(self.view)
        d["view"] = {"shape": list(v.shape), "b64": base64.b64encode(v.tobytes()).decode("ascii")}
        d["center_px"] = list(self.center_px)
        return json.dumps(d)

    @classmethod
    def from_json(cls, line: str) -> "GraspSample":
        d = json.loads(line)
        raw = base64.b64decode(d["view"]["b64"])
        d["view"] = np.frombuffer(raw, dtype=np.uint8).reshape(d["view"]["shape"]).copy()
        d["center_px"] = tuple(d["center_px"])
        return cls(**d)


def view_to_uint8(view: np.ndarray) -> np.ndarray:
    return np.clip(np.round(np.asarray(view, dtype=np.float32) * 255.0), 0, 255).astype(np.uint8)


def view_to_float(view: np.ndarray) -> np.ndarray:
    return np.asarray(view, dtype=np.float32) / 255.0


@dataclass(frozen=True)
class ReplayContents:
    samples: tuple[GraspSample, ...]
    truncated_lines: int  # lines an interrupted writer left incomplete (skipped)


class ReplayWriter:
    """Appends samples to ``<folder>/<name>.jsonl``; one durable line per sample."""

    def __init__(self, folder: Path | str, name: str):
        if not name or "/" in name or name.startswith("."):
            raise ConfigError(f"replay writer name must be a plain file stem, got {name!r}")
        self.path = Path(folder) / f"{name}{SUFFIX}"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._repair_tail()

    def _repair_tail(self) -> None:
        """An interrupted write can leave a last line without its newline; start on a fresh line
        so the next sample is not glued to it (load skips the broken one)."""
        if self.path.exists() and self.path.stat().st_size > 0:
            with self.path.open("rb") as f:
                f.seek(-1, os.SEEK_END)
                last = f.read(1)
            if last != b"\n":
                with self.path.open("ab") as f:
                    f.write(b"\n")

    def append(self, sample: GraspSample) -> None:
        line = sample.to_json() + "\n"
        with self.path.open("a", encoding="utf-8") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())


def load_replay(folder: Path | str) -> ReplayContents:
    """Every complete sample in the folder's replay files (sorted by file, then line order)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise PerceptionError(f"replay folder {folder} does not exist; "
                              f"collect with `python -m learning.collect_grasps`")
    samples, bad = [], 0
    for path in sorted(folder.glob(f"*{SUFFIX}")):
        with path.open(encoding="utf-8") as f:
            for line in f:
                line = line.strip()
                if not line:
                    continue
                try:
                    samples.append(GraspSample.from_json(line))
                except (json.JSONDecodeError, KeyError, TypeError, ValueError, PerceptionError):
                    bad += 1
    return ReplayContents(tuple(samples), bad)


def done_episodes(folder: Path | str) -> set[int]:
    """Episode indices with at least one stored sample (a restarted collector skips them)."""
    folder = Path(folder)
    if not folder.is_dir():
        return set()
    return {s.episode for s in load_replay(folder).samples}
