"""Follows an episode on the blackboard after every tick: keeps each observation's coverage and
overhead image, pairs every action with the observation after it, prints one line per action
(primitive, parameters, coverage before -> after) and saves an overhead image per action."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import py_trees

from executive.report import save_overhead
from trees.keys import ACTION_LOG_KEY

_BB = py_trees.blackboard.Blackboard


@dataclass(frozen=True)
class ActionRow:
    index: int  # attempt number
    executed: bool  # False: the skill refused its plan before moving (not an action)
    phase: str
    primitive: str
    label: str
    params: object
    success: bool
    reason: str
    coverage_before: float | None
    coverage_after: float | None
    duration_s: float
    image: str | None
    source: str = ""  # trees.episode.ActionRecord.source ("restore" or "" for the grasp policy)


def describe_params(params) -> str:
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.3g}"
        if isinstance(v, tuple):
            return "(" + ", ".join(fmt(x) for x in v) + ")"
        return str(v)

    fields = getattr(params, "__dataclass_fields__", None)
    if not fields:
        return repr(params)
    return " ".join(f"{k}={fmt(getattr(params, k))}" for k in fields if getattr(params, k) is not None)


class ProgressReporter:
    def __init__(self, out_dir: Path, emit: Callable[[str], None] = print):
        self.out_dir = Path(out_dir)
        self.emit = emit
        self.observations: dict[int, tuple[float, np.ndarray]] = {}
        self.rows: list[ActionRow] = []
        self._pending = []
        self._seen_records = 0

    def _get(self, key, default=None):
        return _BB.storage.get(key, default)

    def on_observation(self, count, frame, mask, coverage, keypoints) -> None:
        """Observe's listener (tree.setup(observation_listener=...))."""
        self.observations[count] = (float(coverage), frame.rgb)
        if count == 1:
            save_overhead(frame.rgb, self.out_dir / "overhead_00_initial.png")

    def on_tick(self, tree=None) -> None:
        log = self._get(ACTION_LOG_KEY, ()) or ()
        self._pending.extend(log[self._seen_records:])
        self._seen_records = len(log)
        self._resolve()

    def _resolve(self, final: tuple[float | None, np.ndarray | None] | None = None) -> None:
        still = []
        for rec in self._pending:
            after = self.observations.get(rec.observation_index + 1, final)
            if after is None:
                still.append(rec)
                continue
            coverage, rgb = after
            image = None if rgb is None else save_overhead(
                rgb, self.out_dir / f"overhead_{rec.index:02d}_{rec.primitive}.png").name
            row = ActionRow(rec.index, rec.executed, rec.phase, rec.primitive, rec.label, rec.params, rec.success,
                            rec.reason, rec.coverage_before, coverage, rec.duration_s, image, rec.source)
            self.rows.append(row)
            self.emit(self.format_row(row))
        self._pending = still

    def finish(self, final_coverage: float | None, final_rgb: np.ndarray | None) -> None:
        """Actions with no observation after them (the last fold step) get the final measurement;
        ``None`` when there is none (then their coverage after is unknown)."""
        self._resolve(final=(final_coverage, final_rgb))

    @staticmethod
    def format_row(row: ActionRow) -> str:
        before = "?" if row.coverage_before is None else f"{row.coverage_before:.3f}"
        after = "?" if row.coverage_after is None else f"{row.coverage_after:.3f}"
        outcome = "ok" if row.success else f"FAILED ({row.reason})"
        kind = "action" if row.executed else "refused"
        where = f"{row.phase}, {row.source}" if row.source else row.phase
        return (f"{kind} {row.index:2d} [{where}] {row.primitive} {describe_params(row.params)}: "
                f"coverage {before} -> {after}, {row.duration_s:.1f} s, {outcome}")
