"""``fold_towel`` from saved towel states that lie past the unfold gate: how often the fold itself
succeeds, per fold plan.

    python -m benchmarks.fold_states --states DIR [--census CENSUS_DIR] --carry longer|corners --out DIR

The states are ``.npz`` cloth states whose name ends in their development seed, e.g. the strip
states of ``python -m benchmarks.folded_edge --states-only DIR`` (``long-partial-2004.npz``);
``--census`` adds, from a ``benchmarks.census`` folder, each episode's state at the observation
where its unfold gate opened (episodes that never reached the fold are skipped). Each state runs
as its own ``python -m executive.run --tree fold_towel --init-file STATE --seed SEED
--fold-carry CARRY`` (its run folder under ``DIR/runs/``); the fold judge's verdict of each is
written to ``DIR/results.json`` (with the provenance block) and ``DIR/results.md``, which
``--render DIR/results.json`` regenerates. Exit codes: 0 done, 2 bad usage (no states, a state
whose name gives no seed, a seed outside the development range).
"""
from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from executive.exit_codes import EXIT_USAGE
from executive.seeds import DEVELOPMENT, split_of
from trees.config import TOWEL_FOLD_CARRIES, TowelFoldConfig

SEED_IN_NAME = re.compile(r"(\d+)$")


@dataclass(frozen=True)
class FoldState:
    name: str
    path: Path
    seed: int


@dataclass(frozen=True)
class FoldStateResult:
    name: str
    seed: int
    coverage_start: float | None
    folded: bool
    area_ratio: float | None
    mean_distance_cm: float | None
    reason: str
    fold_actions: int


class UsageError(ValueError):
    pass


def states_in(folder: Path) -> list[FoldState]:
    """Every ``*.npz`` in ``folder``, its seed read from the end of its name."""
    out = []
    for path in sorted(Path(folder).glob("*.npz")):
        m = SEED_IN_NAME.search(path.stem)
        if m is None:
            raise UsageError(f"state {path.name!r} does not end in its seed (e.g. long-partial-2004.npz)")
        out.append(FoldState(path.stem, path, int(m.group(1))))
    return out


def census_gate_states(census: Path) -> list[FoldState]:
    """Per episode of a ``benchmarks.census`` folder that began folding, the cloth state the
    observation that opened the gate saved (``cloth_NN.npz``: the initial observation is 01, each
    unfold action adds one). The first fold step observes the same cloth again, so the next file
    must hold the same nodes; an episode where it does not (an observation retried, say) is left
    out with a line saying so, rather than folded from a state the gate never saw."""
    out = []
    for trial in sorted(Path(census).glob("trials/*/seed-*")):
        summary = trial / "summary.json"
        if not summary.is_file():
            continue
        s = json.loads(summary.read_text())
        if not s.get("fold_actions"):
            continue
        k = int(s["unfold_actions"]) + 1
        path, again = trial / f"cloth_{k:02d}.npz", trial / f"cloth_{k + 1:02d}.npz"
        if not (path.is_file() and again.is_file()
                and np.array_equal(np.load(path)["nodes_m"], np.load(again)["nodes_m"])):
            print(f"benchmarks.fold_states: {trial.name}: no saved state matches its first fold step's "
                  f"observation; left out", file=sys.stderr)
            continue
        out.append(FoldState(f"census-{s['seed']}", path, int(s["seed"])))
    return out


def run_state(state: FoldState, carry: str, out: Path) -> FoldStateResult:
    run_dir = out / "runs" / state.name
    cmd = [sys.executable, "-m", "executive.run", "--tree", "fold_towel", "--init-file", str(state.path),
           "--seed", str(state.seed), "--fold-carry", carry, "--out", str(run_dir)]
    subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    summary = run_dir / "summary.json"
    if not summary.is_file():
        return FoldStateResult(state.name, state.seed, None, False, None, None, "no summary written", 0)
    s = json.loads(summary.read_text())
    v = s.get("fold_verdict") or {}
    reason = v.get("reason") or ("" if s.get("folded") else (s.get("failure_reason") or ""))
    dist = v.get("mean_distance_m")
    return FoldStateResult(state.name, state.seed, s.get("coverage_after_unfold") or s.get("coverage_initial"),
                           bool(s.get("folded")), v.get("area_ratio"), None if dist is None else 100 * dist,
                           reason, int(s.get("fold_actions") or 0))


def render(data: dict) -> str:
    """``results.md`` from a ``results.json`` of this benchmark alone."""
    meta, trials = data["meta"], data["trials"]
    fmt = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
    lines = [f"# fold_towel from {len(trials)} saved towel states past the unfold gate", "",
             f"Fold carry: `{data['carry']}` (`TowelFoldConfig.carry`)", "",
             f"Command: `{meta['command']}`", "", f"Commit: `{meta.get('commit')}`", "",
             "| state | seed | coverage at the fold | folded | area x ideal | mean node distance (cm) | why not |",
             "|---|---|---|---|---|---|---|"]
    for t in trials:
        lines.append(f"| {t['name']} | {t['seed']} | {fmt(t['coverage_start'], '.3f')} | "
                     f"{'yes' if t['folded'] else 'no'} | {fmt(t['area_ratio'], '.2f')} | "
                     f"{fmt(t['mean_distance_cm'], '.2f')} | {t['reason']} |")
    folded = sum(t["folded"] for t in trials)
    lines += ["", f"Folded: {folded} of {len(trials)}.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    from executive.evaluate import render_command, write_record

    argv = sys.argv[1:] if argv is None else argv
    rc = render_command(argv, lambda path: render(json.loads(path.read_text())))
    if rc is not None:
        return rc
    ap = argparse.ArgumentParser(prog="python -m benchmarks.fold_states",
                                 description="fold_towel from saved towel states past the unfold gate")
    ap.add_argument("--states", type=Path, default=None, help="a folder of <name>-<seed>.npz cloth states")
    ap.add_argument("--census", type=Path, default=None,
                    help="a benchmarks.census folder: add each episode's state where its gate opened")
    ap.add_argument("--carry", choices=TOWEL_FOLD_CARRIES, default=TowelFoldConfig().carry)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    try:
        if args.states is None and args.census is None:
            raise UsageError("give --states DIR and/or --census DIR")
        for folder in (args.states, args.census):
            if folder is not None and not folder.is_dir():
                raise UsageError(f"{str(folder)!r} is not a folder")
        states = (states_in(args.states) if args.states else []) + (census_gate_states(args.census)
                                                                    if args.census else [])
        if not states:
            raise UsageError("no states found")
        outside = sorted({s.seed for s in states if split_of(s.seed) != DEVELOPMENT})
        if outside:
            raise UsageError(f"seeds {outside} are not development seeds; plans are compared on development "
                             f"states only (executive.seeds)")
        if args.workers < 1:
            raise UsageError(f"--workers must be >= 1, got {args.workers}")
    except UsageError as e:
        print(f"benchmarks.fold_states: {e}", file=sys.stderr)
        return EXIT_USAGE
    args.out.mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(args.workers) as pool:
        results = list(pool.map(lambda s: run_state(s, args.carry, args.out), states))
    for r in results:
        print(f"{r.name}: {'folded' if r.folded else 'not folded'}"
              + (f", area {r.area_ratio:.2f} x ideal" if r.area_ratio is not None else "")
              + (f" ({r.reason})" if r.reason else ""), flush=True)
    folded = sum(r.folded for r in results)
    print(f"folded {folded} of {len(results)} (carry {args.carry})")

    from dataclasses import replace

    from executive.provenance import describe
    from executive.weights import keypoint_weights_option
    from trees.config import TreeConfig

    base = TreeConfig()
    config = replace(base, towel_fold=replace(base.towel_fold, carry=args.carry))
    meta = describe(config, argv, "benchmarks.fold_states", [s.seed for s in states],
                    {"keypoints": keypoint_weights_option(None, False)})
    data = {"meta": dict(meta), "carry": args.carry,
            "rows": {f"towel folded from states past the gate (carry {args.carry})":
                     {"now": folded / len(results)}},
            "summary": {"folded": folded, "trials": len(results)},
            "trials": [asdict(r) for r in results]}
    write_record(args.out, data, render)
    return 0


if __name__ == "__main__":
    sys.exit(main())
