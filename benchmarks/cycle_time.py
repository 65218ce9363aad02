"""Cycle time in the pybullet dry-run: ``python -m benchmarks.cycle_time [--seeds 3] [--garments towel,tshirt]
[--only fling,pick_place,pick_drag,fold] [--park-limits gen3_urdf|planner] [--before OLD/results.json]
[--out docs/results/cycle-time]``.

Runs each primitive on each garment over the first ``--seeds`` development seeds
(``executive.seeds.development_seeds``) and prints, per primitive, where the robot's (simulated)
time goes, phase by phase, from the skills' own phase record (``SkillLeaf.phase_times``), and the
dry-run's own speed: wall seconds per simulated second per phase kind (free motion, cloth held,
settle wait) and the share of control periods in which the cloth lay at rest and the world
skipped its physics. Writes ``results.json`` (the issue's table as ``rows``: name -> {"now",
"goal"}, the per-phase breakdown, every run, ``meta``) and ``results.md`` rendered from it.

The trials, grasp points from the simulator's ground truth (this measures the skills, not a policy):

- fling: from the crumpled state of the seed; towel by two adjacent corners (the ranking of
  ``benchmarks.skills.ranked_corner_pairs``, long edge preferred, the next pair when a plan is
  refused before anything moved), T-shirt by its shoulders;
- pick & place: the flat state of the seed; a keypoint drawn from the seed moved 8-15 cm in a
  drawn direction (as ``benchmarks.skills.pick_place_trial``);
- pick & drag: the flat state; one arm pins the cloth's centre (the mask centroid), the other
  drags a drawn corner (towel) or sleeve cuff (T-shirt) away from it;
- one fold step, both arms: the flat state; towel in half along its midline (the -y edge's corners
  onto their mirror partners, as ``benchmarks.skills.fold_trial``), T-shirt shoulders onto the
  waist (``trees.fold_plans.tshirt_shoulders_to_waist``'s fractions).

``--park-limits`` sets ``GraspMotionConfig.park_limits`` (the approach's and the retreat's joint
limits) for every skill, so that a before/after pair of records can come from the same tree;
``--before`` puts an earlier record's figures and cloth digests beside this one's.

Each run gets a fresh world. A run's record includes a digest of the cloth's final node positions,
so two records of the same command say whether a change left the cloth's outcome unchanged.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import time
from collections import defaultdict
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import py_trees
from py_trees.common import Status

from benchmarks import skills as bench
from executive.seeds import development_seeds, split_of, split_of_all
from sim.states import InitialStates
from skills.config import PARK_LIMITS
from skills.errors import FailureCategory

PRIMITIVES = ("fling", "pick_place", "pick_drag", "fold")
GARMENTS = ("towel", "tshirt")
TITLES = {"fling": "fling", "pick_place": "pick & place", "pick_drag": "pick & drag", "fold": "one fold step"}
# Phase kinds (``phase_kind``): what the arms are doing, which is what decides the physics' work.
FREE, HELD, SETTLE, INSTANT = "free motion", "cloth held", "settle wait", "instant"
KINDS = (FREE, HELD, SETTLE)
DEFAULT_OUT = Path("docs") / "results" / "cycle-time"

# Issue 21's table: (row name, primitive or garment it is measured on, goal).
GOALS = {
    "fling, robot seconds (median)": 8.0,
    "pick & place, robot seconds (median)": 3.5,
    "pick & drag, robot seconds (median)": 3.5,
    "one fold step (both arms), robot seconds (median)": 5.0,
    "dry-run real-time factor, towel (these skills, no perception)": 2.0,
    "dry-run real-time factor, T-shirt (these skills, no perception)": 1.5,
}


# ---- records --------------------------------------------------------------------------------
@dataclass(frozen=True)
class PhaseRecord:
    """One phase of one run: robot (simulated) seconds, the wall seconds its control periods took,
    and how many of those periods ran physics."""

    label: str
    kind: str
    robot_s: float
    wall_s: float
    periods: int
    physics_periods: int


@dataclass(frozen=True)
class RunRecord:
    primitive: str
    garment: str
    seed: int
    status: str
    reason: str
    robot_s: float  # the skill result's duration_s
    wall_s: float  # the leaf's wall time, planning and camera renders included
    render_wall_s: float
    renders: int
    phases: tuple[PhaseRecord, ...]
    coverage_after: float
    cloth_digest: str  # sha1 of the final cloth node positions (float64), first 16 hex digits

    @property
    def ok(self) -> bool:
        return self.status == "SUCCESS"


def phase_kind(phase_type: str, cloth_held: bool, duration_s: float) -> str:
    """``FREE`` (arms move, no cloth held), ``HELD`` (a gripper holds cloth: moving, stretching or
    letting it hang), ``SETTLE`` (arms still after a release) or ``INSTANT`` (grippers, checks,
    replans: no time)."""
    if duration_s <= 0.0:
        return INSTANT
    if cloth_held:
        return HELD
    return SETTLE if phase_type == "Hold" else FREE


# ---- instrumentation of one world ------------------------------------------------------------
class WorldMeter:
    """Wraps ``world.step`` and ``world.capture`` to time them (wall clock) and to tell, per control
    period, whether physics ran (``world.n_physics_steps`` moved)."""

    def __init__(self, world):
        self.world = world
        self.steps: list[tuple[float, float, float, bool]] = []  # (sim start, sim dt, wall dt, physics)
        self.render_wall_s = 0.0
        self.renders = 0
        self._step, self._capture = world.step, world.capture
        world.step, world.capture = self._timed_step, self._timed_capture

    def _timed_step(self):
        t0, n0, w0 = self.world.time_s(), self.world.n_physics_steps, time.perf_counter()
        busy = self._step()
        self.steps.append((t0, self.world.time_s() - t0, time.perf_counter() - w0, self.world.n_physics_steps > n0))
        return busy

    def _timed_capture(self, camera: str = "overhead"):
        w0 = time.perf_counter()
        frame = self._capture(camera)
        self.render_wall_s += time.perf_counter() - w0
        self.renders += 1
        return frame

    def reset(self) -> None:
        self.steps.clear()
        self.render_wall_s, self.renders = 0.0, 0


def phase_records(phase_times, steps) -> tuple[PhaseRecord, ...]:
    """Join a leaf's ``phase_times`` with the metered control periods (by backend clock: a period
    belongs to the phase whose window holds its start)."""
    out = []
    for pt in phase_times:
        lo, hi = pt.start_s - 1e-9, pt.start_s + pt.duration_s - 1e-9
        mine = [s for s in steps if lo <= s[0] < hi] if pt.duration_s > 0 else []
        out.append(PhaseRecord(pt.label, phase_kind(pt.phase_type, pt.cloth_held, pt.duration_s),
                               float(pt.duration_s), float(sum(s[2] for s in mine)), len(mine),
                               sum(1 for s in mine if s[3])))
    return tuple(out)


def cloth_digest(nodes_m: np.ndarray) -> str:
    return hashlib.sha1(np.ascontiguousarray(nodes_m, dtype=np.float64).tobytes()).hexdigest()[:16]


# ---- the trials -----------------------------------------------------------------------------
def _set_params(key: str, params) -> None:
    py_trees.blackboard.Blackboard.set(key, params)


def _config(primitive: str, park_limits: str):
    """The primitive's default config with ``GraspMotionConfig.park_limits`` set."""
    from dataclasses import replace

    from skills.config import FlingConfig, FoldConfig, PickDragConfig, PickPlaceConfig
    cfg = {"fling": FlingConfig, "pick_place": PickPlaceConfig, "pick_drag": PickDragConfig, "fold": FoldConfig}[primitive]()
    return replace(cfg, grasp=replace(cfg.grasp, park_limits=park_limits))


def _fling_leaves(rig, garment: str, seed: int, park_limits: str):
    """Yield (leaf) per corner pair to try; the caller stops at the first that moved or succeeded."""
    from skills.fling import Fling
    w = rig.world
    InitialStates().apply(w, "crumpled", seed)
    if garment == "towel":
        grasps = bench.corner_grasp_points(w)
        points = {n: g[0] for n, g in grasps.items()}
        pairs = bench.ranked_corner_pairs(w, prefer_long_edge=True, grasps=grasps)
    else:
        points, pairs = w.keypoint_positions_m(), [("left_shoulder", "right_shoulder")]
    for a, b in pairs:
        bench.observe(w)
        _set_params("/params/fling", bench.line_params(w, points[a], points[b]))
        yield Fling("fling", "/params/fling", _config("fling", park_limits))


def _pick_place_leaf(rig, garment: str, seed: int, park_limits: str):
    from skills.params import PickPlaceParams
    from skills.pick_place import PickPlace
    w = rig.world
    InitialStates().apply(w, "flat", seed)
    rng = np.random.default_rng(seed)
    names = sorted(w.garment.keypoints)
    start = w.cloth_nodes_m()[w.garment.keypoints[names[int(rng.integers(len(names)))]]]
    ang, dist = rng.uniform(0, 2 * np.pi), rng.uniform(0.08, 0.15)
    target = start + np.array([dist * np.cos(ang), dist * np.sin(ang), 0.0])
    target[2] = 0.0
    bench.observe(w)
    _set_params("/params/pp", PickPlaceParams(bench.pixel_of(w, start), bench.pixel_of(w, target)))
    return PickPlace("pick_place", "/params/pp", _config("pick_place", park_limits))


def _pick_drag_leaf(rig, garment: str, seed: int, park_limits: str):
    from skills.geometry import mask_centroid_px
    from skills.pick_drag import PickDrag
    w = rig.world
    InitialStates().apply(w, "flat", seed)
    rng = np.random.default_rng(seed)
    frame, mask = bench.observe(w)
    centre = w.camera("overhead").pixel_ray_to_plane(np.asarray(mask_centroid_px(mask))[None], 0.0)[0]
    names = ("corner1", "corner2", "corner3", "corner4") if garment == "towel" else ("left_sleeve", "right_sleeve")
    drag = w.keypoint_positions_m()[names[int(rng.integers(len(names)))]]
    _set_params("/params/pd", bench.line_params(w, centre, drag))
    return PickDrag("pick_drag", "/params/pd", _config("pick_drag", park_limits))


def _fold_leaf(rig, garment: str, seed: int, park_limits: str):
    from skills.fold import Fold
    from skills.params import FoldParams
    w = rig.world
    InitialStates().apply(w, "flat", seed)
    nodes, kp = w.cloth_nodes_m(), w.garment.keypoints
    if garment == "towel":
        flat = w.garment.vertices_m
        corners = sorted(("corner1", "corner2", "corner3", "corner4"), key=lambda n: flat[kp[n], 1])
        picks, places = [], []
        for n in corners[:2]:
            m = flat[kp[n]].copy()
            m[1] *= -1
            picks.append(nodes[kp[n]])
            places.append(nodes[int(np.argmin(np.linalg.norm(flat[:, :2] - m[:2], axis=1)))])
    else:
        from trees.config import TshirtFoldConfig
        cfg = TshirtFoldConfig()
        picks, places = [], []
        for side in ("left", "right"):
            hem, shoulder = nodes[kp[f"{side}_waist"]], nodes[kp[f"{side}_shoulder"]]
            picks.append(hem + cfg.shoulder_pick_fraction * (shoulder - hem))
            places.append(hem + cfg.shoulder_place_fraction * (shoulder - hem))
    bench.observe(w)
    _set_params("/params/fold", FoldParams(tuple(bench.pixel_of(w, p) for p in picks),
                                           tuple(bench.pixel_of(w, p) for p in places)))
    return Fold("fold", "/params/fold", _config("fold", park_limits))


def run_trial(primitive: str, garment: str, seed: int, park_limits: str = "gen3_urdf") -> RunRecord:
    """One primitive on one garment and seed, in a fresh world; ``park_limits`` as
    ``GraspMotionConfig.park_limits``."""
    rig = bench.make_rig(garment)
    try:
        meter = WorldMeter(rig.world)
        if primitive == "fling":
            leaves = _fling_leaves(rig, garment, seed, park_limits)
        else:
            builder = {"pick_place": _pick_place_leaf, "pick_drag": _pick_drag_leaf, "fold": _fold_leaf}[primitive]
            leaves = iter([builder(rig, garment, seed, park_limits)])
        q0 = rig.world.joint_positions_rad()
        for leaf in leaves:
            meter.reset()  # the state restore and the observation before the skill are not its time
            status, res, wall = bench.run_leaf(leaf, rig)
            moved = not np.allclose(rig.world.joint_positions_rad(), q0, atol=1e-6)
            if status == Status.SUCCESS or moved or res.category not in (FailureCategory.CLEARANCE,
                                                                         FailureCategory.UNREACHABLE):
                break
        w = rig.world
        return RunRecord(primitive, garment, seed, status.name, res.reason, float(res.duration_s), float(wall),
                         meter.render_wall_s, meter.renders, phase_records(leaf.phase_times, meter.steps),
                         float(w.mesh_coverage()), cloth_digest(w.cloth_nodes_m()))
    finally:
        rig.close()


# ---- aggregation ----------------------------------------------------------------------------
def _per_label(run: RunRecord) -> dict[str, tuple[str, float]]:
    """label -> (kind, robot s) for one run; a label met twice (a recovery's release) is summed."""
    out: dict[str, list] = {}
    for ph in run.phases:
        if ph.label in out:
            out[ph.label][1] += ph.robot_s
        else:
            out[ph.label] = [ph.kind, ph.robot_s]
    return {k: (v[0], v[1]) for k, v in out.items()}


def phase_breakdown(runs) -> dict[str, dict]:
    """Per primitive, over its successful runs: the median and mean total robot seconds and, per
    phase label in plan order, its kind and mean / median robot seconds (the means add up to the
    mean total; a phase a run lacks counts 0 s there)."""
    out = {}
    for primitive in dict.fromkeys(r.primitive for r in runs):
        ok = [r for r in runs if r.primitive == primitive and r.ok]
        failed = [r for r in runs if r.primitive == primitive and not r.ok]
        labels: dict[str, str] = {}
        per_run = [_per_label(r) for r in ok]
        for d in per_run:
            for label, (kind, _) in d.items():
                labels.setdefault(label, kind)
        phases = {}
        for label, kind in labels.items():
            values = [d[label][1] if label in d else 0.0 for d in per_run]
            phases[label] = {"kind": kind, "mean_s": float(np.mean(values)), "median_s": float(np.median(values))}
        totals = [r.robot_s for r in ok]
        out[primitive] = {
            "runs": len(ok) + len(failed), "ok": len(ok),
            "failed": [f"{r.garment} seed {r.seed}: {r.reason}" for r in failed],
            "median_s": float(np.median(totals)) if totals else None,
            "mean_s": float(np.mean(totals)) if totals else None,
            "phases": phases,
        }
    return out


def kind_totals(runs) -> dict[str, dict]:
    """Per phase kind: robot s, wall s of its control periods, wall s per robot s, and the share of
    its control periods in which the cloth lay at rest and physics was skipped."""
    acc = defaultdict(lambda: [0.0, 0.0, 0, 0])
    for r in runs:
        for ph in r.phases:
            if ph.kind == INSTANT:
                continue
            a = acc[ph.kind]
            a[0] += ph.robot_s
            a[1] += ph.wall_s
            a[2] += ph.periods
            a[3] += ph.physics_periods
    out = {}
    for kind in KINDS:
        if kind not in acc:
            continue
        robot, wall, periods, physics = acc[kind]
        out[kind] = {"robot_s": robot, "wall_s": wall, "wall_per_robot_s": wall / robot if robot > 0 else None,
                     "at_rest_share": 1.0 - physics / periods if periods else None}
    return out


def real_time_factor(runs) -> float | None:
    """Simulated seconds per wall second over the runs (planning and renders in the wall time)."""
    wall = sum(r.wall_s for r in runs)
    return sum(r.robot_s for r in runs) / wall if wall > 0 else None


def table_rows(runs) -> dict[str, dict]:
    def median(primitive):
        v = [r.robot_s for r in runs if r.primitive == primitive and r.ok]
        return float(np.median(v)) if v else None
    now = {
        "fling, robot seconds (median)": median("fling"),
        "pick & place, robot seconds (median)": median("pick_place"),
        "pick & drag, robot seconds (median)": median("pick_drag"),
        "one fold step (both arms), robot seconds (median)": median("fold"),
        "dry-run real-time factor, towel (these skills, no perception)":
            real_time_factor([r for r in runs if r.garment == "towel"]),
        "dry-run real-time factor, T-shirt (these skills, no perception)":
            real_time_factor([r for r in runs if r.garment == "tshirt"]),
    }
    return {name: {"now": value, "goal": GOALS[name]} for name, value in now.items() if value is not None}


def build_record(runs, meta: dict, before: dict | None = None) -> dict:
    """The JSON record; ``before`` (an earlier record of the same command) is kept in short: its
    commit, rows, phase breakdown and runs, for the comparison in ``render_markdown``."""
    extra = {}
    if before is not None:
        extra["before"] = {"commit": before["meta"]["commit"], "label": before["meta"].get("label", ""),
                           "rows": before["rows"], "phases": before["phases"],
                           "runs": [{k: r[k] for k in ("primitive", "garment", "seed", "status", "robot_s",
                                                       "coverage_after", "cloth_digest")} for r in before["runs"]]}
    return {
        "meta": meta,
        **extra,
        "rows": table_rows(runs),
        "phases": phase_breakdown(runs),
        "speed": {"all": kind_totals(runs),
                  **{g: kind_totals([r for r in runs if r.garment == g]) for g in dict.fromkeys(r.garment for r in runs)}},
        "runs": [asdict(r) for r in runs],
    }


# ---- rendering ------------------------------------------------------------------------------
def _f(v, fmt="{:.2f}") -> str:
    return "-" if v is None else fmt.format(v)


def render_markdown(record: dict) -> str:
    meta = record["meta"]
    before = record.get("before")
    lines = [f"## Cycle time in the dry-run ({meta['seed_split']} seeds {', '.join(map(str, meta['seeds']))}; "
             f"{', '.join(meta['garments'])})", ""]
    if before:
        lines += [f"Before: the same command at commit `{before['commit']}` ({before['label']}).", "",
                  "| measure | before | now | goal |", "|---|---|---|---|"]
    else:
        lines += ["| measure | now | goal |", "|---|---|---|"]
    for name, row in record["rows"].items():
        op = ">=" if "real-time" in name else "<="
        was = f" {_f(before['rows'].get(name, {}).get('now'))} |" if before else ""
        lines.append(f"| {name} |{was} {_f(row['now'])} | {op} {_f(row['goal'], '{:g}')} |")
    lines += ["", "Robot seconds are the skill results' `duration_s` (simulated). The real-time factor is simulated "
              "seconds per wall second over this benchmark's skill runs (planning and camera renders included, "
              "no perception, no observation between actions): not the whole episode of the issue's table.", ""]
    for primitive, b in record["phases"].items():
        was = before["phases"].get(primitive) if before else None
        lines.append(f"### {TITLES.get(primitive, primitive)}: median {_f(b['median_s'])} s, mean {_f(b['mean_s'])} s "
                     f"({b['ok']} of {b['runs']} runs succeeded)"
                     + (f"; before: median {_f(was['median_s'])} s, mean {_f(was['mean_s'])} s" if was else ""))
        lines += ["", "| phase | kind | mean s | median s | share of mean |" + (" mean s before |" if was else ""),
                  "|---|---|---|---|---|" + ("---|" if was else "")]
        for label, ph in b["phases"].items():
            if ph["kind"] == INSTANT:
                continue
            share = ph["mean_s"] / b["mean_s"] if b["mean_s"] else None
            old_s = f" {_f(was['phases'].get(label, {}).get('mean_s'))} |" if was else ""
            lines.append(f"| {label} | {ph['kind']} | {_f(ph['mean_s'])} | {_f(ph['median_s'])} | "
                         f"{_f(share, '{:.0%}')} |{old_s}")
        instant = [label for label, ph in b["phases"].items() if ph["kind"] == INSTANT]
        if instant:
            lines.append(f"\nInstant in the dry-run (0 s): {', '.join(instant)}.")
        for f in b["failed"]:
            lines.append(f"\nFailed: {f}")
        lines.append("")
    lines += ["### The dry-run's own speed", "",
              "| garment | phase kind | robot s | wall s | wall s per robot s | periods cloth at rest (no physics) |",
              "|---|---|---|---|---|---|"]
    for garment, kinds in record["speed"].items():
        for kind, k in kinds.items():
            lines.append(f"| {garment} | {kind} | {_f(k['robot_s'], '{:.1f}')} | {_f(k['wall_s'], '{:.1f}')} | "
                         f"{_f(k['wall_per_robot_s'])} | {_f(k['at_rest_share'], '{:.0%}')} |")
    renders = sum(r["renders"] for r in record["runs"])
    render_s = sum(r["render_wall_s"] for r in record["runs"])
    steps_s = sum(ph["wall_s"] for r in record["runs"] for ph in r["phases"])
    leaf_s = sum(r["wall_s"] for r in record["runs"])
    if before:
        digests = {(r["primitive"], r["garment"], r["seed"]): r["cloth_digest"] for r in before["runs"]}
        same = [r for r in record["runs"] if digests.get((r["primitive"], r["garment"], r["seed"])) == r["cloth_digest"]]
        lines += ["", f"Cloth outcome against before: {len(same)} of {len(record['runs'])} runs end with the cloth's "
                  f"nodes bit for bit as before (same digest)."]
    lines += ["", f"Leaf wall time {leaf_s:.1f} s: control periods {steps_s:.1f} s, camera renders {render_s:.1f} s "
              f"({renders} frames, all asked for by a skill), planning and the rest {leaf_s - steps_s - render_s:.1f} s.",
              "", "### Runs", "", "| primitive | garment | seed | status | robot s | wall s | coverage after | cloth digest |",
              "|---|---|---|---|---|---|---|---|"]
    for r in record["runs"]:
        status = r["status"] + (f" ({r['reason'][:80]})" if r["reason"] else "")
        lines.append(f"| {r['primitive']} | {r['garment']} | {r['seed']} | {status} | {r['robot_s']:.2f} | "
                     f"{r['wall_s']:.1f} | {r['coverage_after']:.3f} | `{r['cloth_digest']}` |")
    lines += ["", f"Command: `{meta['command']}` at commit `{meta['commit']}`"
              + (" (with uncommitted changes in the working tree)" if meta.get("dirty") else "")
              + f"; {meta['wall_s']:.0f} s wall.", ""]
    return "\n".join(lines)


def _git(*args) -> str:
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.cycle_time", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=3, help="how many development seeds, from the first")
    ap.add_argument("--first-seed", type=int, default=None, help="first development seed (default: the range's)")
    ap.add_argument("--garments", default=",".join(GARMENTS))
    ap.add_argument("--only", default=",".join(PRIMITIVES), help="comma-separated primitives")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="folder for results.json and results.md")
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument("--before", type=Path, default=None,
                    help="an earlier results.json of the same command, to compare with (rows, phases, cloth digests)")
    ap.add_argument("--park-limits", choices=PARK_LIMITS, default="gen3_urdf",
                    help="joint limits of the approach and the retreat (GraspMotionConfig.park_limits)")
    ap.add_argument("--label", default="", help="a few words on what this run measures (kept in meta)")
    args = ap.parse_args(argv)
    before = json.loads(args.before.read_text()) if args.before else None
    commit, dirty = _git("rev-parse", "HEAD"), bool(_git("status", "--porcelain", "--untracked-files=no"))
    seeds = development_seeds(args.seeds) if args.first_seed is None else development_seeds(args.seeds, args.first_seed)
    garments = [g for g in args.garments.split(",") if g]
    primitives = [p for p in args.only.split(",") if p]
    for name, known in (("garment", GARMENTS), ("primitive", PRIMITIVES)):
        bad = [x for x in (garments if name == "garment" else primitives) if x not in known]
        if bad:
            ap.error(f"unknown {name} {bad}; known: {', '.join(known)}")
    w0 = time.perf_counter()
    runs = []
    for primitive in primitives:
        for garment in garments:
            for seed in seeds:
                r = run_trial(primitive, garment, seed, args.park_limits)
                runs.append(r)
                print(f"{primitive} {garment} seed {seed}: {r.status} {r.reason} robot {r.robot_s:.2f} s, "
                      f"wall {r.wall_s:.1f} s, coverage {r.coverage_after:.3f}, cloth {r.cloth_digest}", flush=True)
    argv_text = " ".join(argv) if argv is not None else " ".join(sys.argv[1:])
    meta = {"command": f"python -m benchmarks.cycle_time {argv_text}".strip(),
            "commit": commit, "dirty": dirty, "label": args.label, "park_limits": args.park_limits,
            "seeds": seeds, "seed_split": split_of_all(seeds), "seed_splits": {str(s): split_of(s) for s in seeds},
            "garments": garments, "primitives": primitives, "wall_s": time.perf_counter() - w0}
    record = build_record(runs, meta, before)
    text = render_markdown(record)
    print("\n" + text)
    if not args.no_write:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "results.json").write_text(json.dumps(record, indent=2) + "\n")
        (args.out / "results.md").write_text(text)
    return record


if __name__ == "__main__":
    main()
