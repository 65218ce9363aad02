"""A towel with a strip folded back along one edge, flung by the unfolded and by the folded edge.

    python -m benchmarks.folded_edge --edge short --seeds 8 --first-seed 2000 [--partial] --out DIR
    python -m benchmarks.folded_edge --edge long --partial --seeds 4 --states-only DIR

Per seed the flat towel gets a strip of two or three mesh rows (5 or 7.5 cm) folded back along
one of its short (``--edge short``) or long edges (with ``--partial`` along part of it only, deep
at one end and tapering to nothing), is turned within 0.3 rad of the orientation
whose flung edges the arms reach, moved a little, and settles. ``perception.grasping.folded_edge``
diagnoses it from the overhead mask against the flat capture; then, from the same state, the
fling candidate holding the unfolded edge and the one holding the folded edge are each run
through the fling skill. Printed per seed and written to ``DIR/results.json`` (with the
provenance block) and ``DIR/results.md``, which ``--render DIR/results.json`` regenerates.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import py_trees

from benchmarks.skills import make_rig, observe, run_leaf
from executive.exit_codes import EXIT_USAGE
from perception.grasping.folded_edge import FoldedEdgeConfig, FoldedEdgeDetector
from perception.registration import FlatTemplate, mask_points_m


@dataclass(frozen=True)
class FoldedEdgeTrial:
    seed: int
    strip_rows: int
    coverage_before: float
    diagnosed: bool
    shortfall_m: float | None
    # mesh coverage after the fling held by that edge (None: not diagnosed, or the plan was refused)
    after_unfolded_edge: float | None
    after_folded_edge: float | None
    # which edge the diagnosis named as the folded one: "folded" (right), "unfolded" (wrong),
    # "either" (a full strip, which the outline cannot place), None: not diagnosed
    edge_named: str | None = None


def strip_folded_nodes(flat_nodes_m: np.ndarray, cols: int, rows_back: int, side: str,
                       yaw_rad: float, shift_m, along: str = "short", partial_from: str | None = None) -> np.ndarray:
    """The flat grid (rows of ``cols`` nodes along x, the long side) with its first or last
    ``rows_back`` columns (``along="short"``: a strip along a short edge) or rows (``"long"``)
    folded back over the next ones at the same height (the dry-run's layers do not collide),
    then turned by ``yaw_rad`` about the centre and moved by ``shift_m``. With ``partial_from``
    ("first" or "last" end of the edge) the strip runs along part of the edge only: ``rows_back``
    deep over its first fifth from that end, then half a row shallower per node (so no mesh edge
    stretches much) down to nothing."""
    g = np.asarray(flat_nodes_m, float).reshape(-1, cols, 3).copy()
    if along == "long":
        g = g.transpose(1, 0, 2)  # columns become rows: fold along y below
    axis = 0 if along == "short" else 1
    if side == "last":
        g = g[:, ::-1]
    n_along = g.shape[0]
    depth = np.full(n_along, float(rows_back))
    if partial_from is not None:
        i = np.arange(n_along) if partial_from == "first" else np.arange(n_along)[::-1]
        full = round(0.2 * n_along)
        depth = np.clip(rows_back - 0.5 * (i - full), 0.0, rows_back)
    step = g[:, 1, axis] - g[:, 0, axis]
    line = g[:, 0, axis] + depth * step
    for k in range(int(np.ceil(depth.max()))):
        inside = (g[:, k, axis] - line) * np.sign(step) < 0  # still on the strip's side of the fold line
        g[inside, k, axis] = 2 * line[inside] - g[inside, k, axis]
    if side == "last":
        g = g[:, ::-1]
    if along == "long":
        g = g.transpose(1, 0, 2)
    n = g.reshape(-1, 3).copy()
    c = n[:, :2].mean(axis=0)
    rot = np.array([[np.cos(yaw_rad), -np.sin(yaw_rad)], [np.sin(yaw_rad), np.cos(yaw_rad)]])
    n[:, :2] = (n[:, :2] - c) @ rot.T + c + np.asarray(shift_m, float)
    return n


def _draw(seed: int, along: str, partial: bool):
    """The seed's strip: rows folded back, which side, where a partial strip is deep, yaw, shift."""
    rng = np.random.default_rng(seed)
    rows_back, side = int(rng.integers(2, 4)), str(rng.choice(["first", "last"]))
    partial_from = str(rng.choice(["first", "last"])) if partial else None
    # the flung edges across the table: along the arms' axis one edge's ends lie out of reach
    yaw = (np.pi / 2 if along == "short" else 0.0) + float(rng.uniform(-0.3, 0.3))
    shift = rng.uniform(-0.03, 0.03, 2)
    return rows_back, side, partial_from, yaw, shift


def _grid_cols(flat_nodes_m: np.ndarray) -> int:
    y = np.asarray(flat_nodes_m)[:, 1]
    return int(np.sum(np.isclose(y, y[0])))


def run_trial(seed: int, config: FoldedEdgeConfig | None = None,
              edges: tuple[str, ...] = ("unfolded", "folded"), along: str = "short",
              partial: bool = False) -> FoldedEdgeTrial:
    """One seed; ``edges`` which of the two flings to run (each from the same start); ``partial``:
    the strip along part of the edge only."""
    from dataclasses import replace

    from skills.fling import Fling
    from trees.grasps import to_skill_params

    rows_back, side, partial_from, yaw, shift = _draw(seed, along, partial)
    rig = make_rig("towel")
    try:
        w = rig.world
        flat = w.flat_nodes_m()
        w.set_cloth_state(flat)
        w.settle(0.5)
        frame, mask = observe(w)
        det = FoldedEdgeDetector(FlatTemplate("towel", {}, outline_m=mask_points_m(mask, frame.camera)), config)
        cols = _grid_cols(flat)
        state = strip_folded_nodes(flat, cols, rows_back, side, yaw, shift, along, partial_from)
        w.set_cloth_state(state)
        w.settle(0.5)
        start = w.cloth_nodes_m()
        before = w.mesh_coverage()
        frame, mask = observe(w)
        found = det.diagnose(frame, mask)
        g = start.reshape(-1, cols, 3)
        far = g[:, 0 if side == "last" else -1] if along == "short" else g[0 if side == "last" else -1]
        unfolded_px = frame.camera.project(far.mean(axis=0)[None])[0]
        after, named = {}, None
        if found is not None:
            named = "either"
            if found.folded is not None:
                mids = [e.mean(axis=0) for e in found.edges_px]
                d = [float(np.linalg.norm(m - unfolded_px)) for m in mids]
                named = "folded" if d[found.folded] > d[1 - found.folded] else "unfolded"
            # both flings whatever the diagnosis named, the one nearer the unfolded edge first
            acts = det.flings(replace(found, folded=None), last_fling_px=tuple(unfolded_px))
            for name, act in zip(("unfolded", "folded"), acts):
                if name not in edges:
                    continue
                w.set_cloth_state(start)
                w.set_joint_positions_rad(w.dual_arm.q_retract_rad)
                w.settle(0.5)
                observe(w)
                py_trees.blackboard.Blackboard.set("/params/fling", to_skill_params(act))
                status, res, _ = run_leaf(Fling("fling", "/params/fling"), rig)
                if status != py_trees.common.Status.SUCCESS:
                    print(f"seed {seed}: fling by the {name} edge refused: {res.reason}", file=sys.stderr)
                after[name] = w.mesh_coverage() if status == py_trees.common.Status.SUCCESS else None
        return FoldedEdgeTrial(seed, rows_back, before, found is not None,
                               None if found is None else found.shortfall_m,
                               after.get("unfolded"), after.get("folded"), named)
    finally:
        rig.close()


def save_strip_state(seed: int, path: Path, along: str = "short", partial: bool = False) -> float:
    """The seed's strip state (as ``run_trial`` draws it) settled on the table and saved for
    ``python -m executive.run --init-file``; returns its mesh coverage."""
    rows_back, side, partial_from, yaw, shift = _draw(seed, along, partial)
    rig = make_rig("towel")
    try:
        w = rig.world
        flat = w.flat_nodes_m()
        w.set_cloth_state(strip_folded_nodes(flat, _grid_cols(flat), rows_back, side, yaw, shift, along, partial_from))
        w.settle(0.5)
        np.savez(path, nodes_m=w.cloth_nodes_m(), flat_nodes_m=flat)
        return w.mesh_coverage()
    finally:
        rig.close()


def _mean(values) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def render(data: dict) -> str:
    """``results.md`` from a ``results.json`` of this benchmark alone."""
    meta, summary = data["meta"], data["summary"]
    edge = meta["config"]["edge"]
    fmt = lambda v: "refused" if v is None else f"{v:.3f}"  # noqa: E731
    partial = bool(meta["config"].get("partial"))
    named = any(t.get("edge_named") is not None for t in data["trials"])
    lines = [f"# Towel with an edge folded back{' along part of it' if partial else ''}: one fling by the "
             f"unfolded and by the folded edge ({edge} edges)",
             "", "```bash", meta["command"], "```", "",
             f"Commit `{meta.get('commit', 'unknown')[:7]}`{' (uncommitted changes)' if meta.get('dirty') else ''}; "
             f"seeds {meta['seeds'][0]}-{meta['seeds'][-1]} ({meta['seed_split']}). Coverage is the simulator's mesh "
             "coverage after the one fling, each fling from the same start.", "",
             "| seed | strip rows | coverage before | diagnosed | fling by the unfolded edge | by the folded edge |"
             + (" edge named as folded |" if named else ""),
             "|---|---|---|---|---|---|" + ("---|" if named else "")]
    for t in data["trials"]:
        lines.append(f"| {t['seed']} | {t['strip_rows']} | {t['coverage_before']:.3f} | "
                     f"{'yes' if t['diagnosed'] else 'no'} | {fmt(t['after_unfolded_edge']) if t['diagnosed'] else '-'} | "
                     f"{fmt(t['after_folded_edge']) if t['diagnosed'] else '-'} |" + (f" {t.get('edge_named') or '-'} |" if named else ""))
    lines.append(f"| mean | | {summary['mean_coverage_before']:.3f} | {summary['diagnosed']}/{summary['trials']} | "
                 f"{fmt(summary['mean_after_unfolded_edge'])} | {fmt(summary['mean_after_folded_edge'])} |"
                 + (" |" if named else ""))
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    from executive.evaluate import render_command, write_record

    argv = sys.argv[1:] if argv is None else argv
    rc = render_command(argv, lambda path: render(json.loads(path.read_text())))
    if rc is not None:
        return rc
    ap = argparse.ArgumentParser(description="Flings of a towel with an edge folded back, by each of the two edges")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--first-seed", type=int, default=2000)
    ap.add_argument("--edge", choices=("short", "long"), default="short", help="the edge the strip lies along")
    ap.add_argument("--partial", action="store_true", help="the strip along part of the edge only (deep at one "
                    "end, tapering to nothing)")
    ap.add_argument("--out", type=Path, default=None, help="write results.json (with the provenance block) and "
                    "results.md here")
    ap.add_argument("--states-only", type=Path, default=None, metavar="DIR",
                    help="fling nothing: save each seed's strip state as DIR/<edge>[-partial]-<seed>.npz, for "
                    "python -m executive.run --init-file")
    args = ap.parse_args(argv)
    if args.seeds < 1:
        print(f"benchmarks.folded_edge: --seeds must be >= 1, got {args.seeds}", file=sys.stderr)
        return EXIT_USAGE
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    if args.states_only is not None:
        args.states_only.mkdir(parents=True, exist_ok=True)
        for s in seeds:
            path = args.states_only / f"{args.edge}{'-partial' if args.partial else ''}-{s}.npz"
            print(f"{path}: coverage {save_strip_state(s, path, args.edge, args.partial):.3f}", flush=True)
        return 0
    trials = []
    for s in seeds:
        t = run_trial(s, along=args.edge, partial=args.partial)
        trials.append(t)
        fmt = lambda v: "refused" if v is None else f"{v:.3f}"  # noqa: E731
        print(f"seed {s}: strip of {t.strip_rows} row(s), coverage {t.coverage_before:.3f}, "
              + (f"diagnosed ({t.shortfall_m * 100:.1f} cm short across the edges); fling by the unfolded edge -> "
                 f"{fmt(t.after_unfolded_edge)}, by the folded edge -> {fmt(t.after_folded_edge)}"
                 + (f"; named the {t.edge_named} edge as folded" if t.edge_named not in (None, "either") else "")
                 if t.diagnosed else "not diagnosed"), flush=True)
    summary = {"diagnosed": sum(t.diagnosed for t in trials), "trials": len(trials),
               "mean_coverage_before": float(np.mean([t.coverage_before for t in trials])),
               "mean_after_unfolded_edge": _mean(t.after_unfolded_edge for t in trials),
               "mean_after_folded_edge": _mean(t.after_folded_edge for t in trials)}
    print(f"diagnosed {summary['diagnosed']}/{len(trials)}; mean coverage {summary['mean_coverage_before']:.3f} -> "
          f"{summary['mean_after_unfolded_edge'] or float('nan'):.3f} by the unfolded edge, "
          f"{summary['mean_after_folded_edge'] or float('nan'):.3f} by the folded edge")
    if args.out:
        from executive.jsonable import to_plain
        from executive.provenance import describe
        from skills.config import FlingConfig

        config = {"edge": args.edge, "partial": args.partial, "folded_edge": to_plain(FoldedEdgeConfig()),
                  "fling": to_plain(FlingConfig())}
        meta = describe(config, argv, "benchmarks.folded_edge", seeds, {})
        rows = {"coverage before": {"now": summary["mean_coverage_before"]},
                "after fling by the unfolded edge": {"now": summary["mean_after_unfolded_edge"]},
                "after fling by the folded edge": {"now": summary["mean_after_folded_edge"]}}
        data = {"meta": dict(meta), "rows": rows, "summary": summary, "trials": [asdict(t) for t in trials]}
        write_record(args.out, data, render)
    return 0


if __name__ == "__main__":
    sys.exit(main())
