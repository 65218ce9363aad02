"""``trace.jsonl``: one JSON line per tick, built from py_trees' SnapshotVisitor.

Each line: ``{"tick", "time_s", "changed": {node name: status}, "blackboard": {key: value}}`` with
only the nodes whose status changed and the blackboard keys whose value changed since the previous
tick (the first line holds everything visited and the whole blackboard).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import py_trees

from executive.jsonable import to_jsonable


class TraceRecorder:
    def __init__(self, path: Path, clock: Callable[[], float]):
        self.path = Path(path)
        self.clock = clock
        self.snapshot = py_trees.visitors.SnapshotVisitor()
        self._file = self.path.open("w", encoding="utf-8")
        self._statuses: dict = {}
        self._nodes: list = []
        self._values: dict = {}
        self.ticks = 0

    def attach(self, tree: py_trees.trees.BehaviourTree) -> None:
        self._nodes = list(tree.root.iterate())
        tree.add_visitor(self.snapshot)
        tree.add_post_tick_handler(self.on_tick)

    def _changed_statuses(self) -> dict[str, str]:
        # The snapshot says whether anything on the ticked path changed; only then walk every node,
        # which also catches nodes a parent stopped (INVALID) without ticking them.
        if not self.snapshot.changed:
            return {}
        changed = {}
        for b in self._nodes:
            if self._statuses.get(b.id) != b.status:
                changed[b.name] = b.status.name
                self._statuses[b.id] = b.status
        return changed

    def _changed_blackboard(self) -> dict:
        changed = {}
        for key, value in sorted(py_trees.blackboard.Blackboard.storage.items()):
            j = to_jsonable(value)
            if self._values.get(key, object()) != j:
                changed[key] = j
                self._values[key] = j
        return changed

    def on_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        self.ticks += 1
        line = {"tick": self.ticks, "time_s": round(float(self.clock()), 6), "changed": self._changed_statuses(),
                "blackboard": self._changed_blackboard()}
        self._file.write(json.dumps(line, separators=(",", ":")) + "\n")

    def write_event(self, event: str, **fields) -> None:
        """A non-tick line (``{"event": ...}``), e.g. the interrupt."""
        self._file.write(json.dumps({"event": event, "time_s": round(float(self.clock()), 6),
                                     **to_jsonable(fields)}) + "\n")

    def flush(self) -> None:
        if not self._file.closed:
            self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.flush()
            self._file.close()
