"""What each kind of unfold action did to coverage, by the coverage it started from, over the
episodes of finished runs (``benchmarks.census`` or ``executive.evaluate`` folders).

    python -m benchmarks.fling_kinds RUN_DIR [RUN_DIR ...] [--fabric towel] --out DIR

Every ``summary.json`` under each folder is one episode; every executed unfold action in its
action log counts under its kind: a fling held by both ends of a garment edge (its grasps a known
width apart: detected or outline corners, a folded edge's ends), a centre-line fling (held at the
mask's extremes on a line through its centre, ``perception.grasping.base.is_centre_line_fling``),
a pick & place (one arm or both) or a pick & drag; and under the band of the coverage it started
from. ``DIR/results.json`` (provenance block, the episodes' commits) and ``DIR/results.md``;
``--render DIR/results.json`` regenerates the markdown. Only development seeds are read: this
is for choosing. Exit codes: 0 done, 2 bad usage (no episodes, an evaluation seed among them).
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from executive.exit_codes import EXIT_USAGE
from executive.seeds import DEVELOPMENT, split_of

BANDS = ((0.0, 0.3), (0.3, 0.6), (0.6, 0.8), (0.8, 0.9), (0.9, 1.1))
KINDS = ("edge fling", "centre-line fling", "pick & place", "pick & drag")


@dataclass(frozen=True)
class Action:
    seed: int
    index: int
    kind: str
    coverage_before: float
    coverage_after: float


@dataclass(frozen=True)
class Cell:
    kind: str
    band: str
    actions: int
    mean_before: float
    mean_after: float
    mean_gain: float
    worse: int  # actions that ended below where they started


class UsageError(ValueError):
    pass


def kind_of(row: dict) -> str | None:
    primitive = row.get("primitive")
    if primitive == "fling":
        params = row.get("params") or {}
        return "centre-line fling" if params.get("width_px") is None else "edge fling"
    return {"pick_place": "pick & place", "pick_drag": "pick & drag"}.get(primitive)


def episode_actions(summary: dict) -> list[Action]:
    out = []
    for row in summary.get("action_log") or ():
        kind = kind_of(row)
        before, after = row.get("coverage_before"), row.get("coverage_after")
        if (not row.get("executed") or row.get("phase") != "unfold" or kind is None
                or before is None or after is None):
            continue
        out.append(Action(int(summary["seed"]), int(row.get("index", 0)), kind, float(before), float(after)))
    return out


def band_of(coverage: float) -> str:
    for lo, hi in BANDS:
        if lo <= coverage < hi:
            return f"{lo:.1f}-{min(hi, 1.0):.1f}"
    return f">= {BANDS[-1][1]:.1f}"


def tabulate(actions: list[Action]) -> list[Cell]:
    cells = []
    for kind in KINDS:
        for lo, hi in BANDS:
            mine = [a for a in actions if a.kind == kind and lo <= a.coverage_before < hi]
            if not mine:
                continue
            n = len(mine)
            before = sum(a.coverage_before for a in mine) / n
            after = sum(a.coverage_after for a in mine) / n
            cells.append(Cell(kind, band_of(lo), n, round(before, 4), round(after, 4), round(after - before, 4),
                              sum(a.coverage_after < a.coverage_before for a in mine)))
    return cells


def collect(folders: list[Path], fabric: str) -> tuple[list[dict], list[dict]]:
    """(summaries of ``fabric``, one entry per folder: where, how many episodes, their commits)."""
    summaries, inputs = [], []
    for folder in folders:
        if not folder.is_dir():
            raise UsageError(f"{str(folder)!r} is not a folder")
        mine = []
        for path in sorted(folder.rglob("summary.json")):
            s = json.loads(path.read_text())
            if s.get("fabric") == fabric and s.get("seed") is not None:
                mine.append(s)
        commits = sorted({str((s.get("provenance") or {}).get("commit")) for s in mine})
        inputs.append({"folder": folder.name, "episodes": len(mine), "commits": commits})
        summaries += mine
    if not summaries:
        raise UsageError(f"no {fabric} episodes (summary.json) under {', '.join(str(f) for f in folders)}")
    outside = sorted({int(s["seed"]) for s in summaries if split_of(int(s["seed"])) != DEVELOPMENT})
    if outside:
        raise UsageError(f"seeds {outside} are not development seeds; actions are compared on development "
                         f"episodes only (executive.seeds)")
    return summaries, inputs


def render(data: dict) -> str:
    """``results.md`` from a ``results.json`` of this benchmark alone."""
    meta = data["meta"]
    lines = [f"# Unfold actions by kind and starting coverage, {data['fabric']}, {data['episodes']} development "
             f"episodes", "", f"Command: `{meta['command']}`", "",
             "Episodes: " + "; ".join(f"`{i['folder']}` ({i['episodes']}, commit "
                                      f"{', '.join('`' + c[:7] + '`' for c in i['commits'])})"
                                      for i in data["inputs"]), "",
             "| action | coverage before | actions | mean before | mean after | mean gain | ended lower |",
             "|---|---|---|---|---|---|---|"]
    for c in data["cells"]:
        lines.append(f"| {c['kind']} | {c['band']} | {c['actions']} | {c['mean_before']:.3f} | "
                     f"{c['mean_after']:.3f} | {c['mean_gain']:+.3f} | {c['worse']} |")
    lines += ["", "A centre-line fling holds the cloth at the mask's extremes on a line through its centre (no "
              "garment edge known); an edge fling holds both ends of one edge.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    from executive.evaluate import render_command, write_record

    argv = sys.argv[1:] if argv is None else argv
    rc = render_command(argv, lambda path: render(json.loads(path.read_text())))
    if rc is not None:
        return rc
    ap = argparse.ArgumentParser(prog="python -m benchmarks.fling_kinds",
                                 description="unfold actions by kind and starting coverage over finished runs")
    ap.add_argument("runs", type=Path, nargs="+", help="census or evaluation folders")
    ap.add_argument("--fabric", choices=("towel", "tshirt"), default="towel")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    try:
        summaries, inputs = collect(args.runs, args.fabric)
    except UsageError as e:
        print(f"benchmarks.fling_kinds: {e}", file=sys.stderr)
        return EXIT_USAGE
    actions = [a for s in summaries for a in episode_actions(s)]
    cells = tabulate(actions)
    for c in cells:
        print(f"{c.kind:18s} {c.band:8s} n={c.actions:3d}  {c.mean_before:.3f} -> {c.mean_after:.3f} "
              f"({c.mean_gain:+.3f}), {c.worse} lower")

    from executive.provenance import describe
    from trees.config import TreeConfig

    seeds = sorted({int(s["seed"]) for s in summaries})
    # The configuration that ran is each episode's own (in its summary); this block names the code
    # that tabulated them.
    meta = describe(TreeConfig(), argv, "benchmarks.fling_kinds", seeds, {})
    # The README's results table shows the band the centre-line fling bar is about.
    rows = {f"{c.kind} from {c.band}, mean gain": {"now": c.mean_gain} for c in cells if c.band == "0.6-0.8"}
    data = {"meta": dict(meta), "fabric": args.fabric, "episodes": len(summaries), "inputs": inputs,
            "rows": rows, "cells": [asdict(c) for c in cells], "actions": [asdict(a) for a in actions]}
    write_record(args.out, data, render)
    return 0


if __name__ == "__main__":
    sys.exit(main())
