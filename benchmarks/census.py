"""``python -m benchmarks.census``: why episodes do not end folded, over development seeds.

Runs (or resumes) ``executive.evaluate`` trials on development seeds and files every episode that
did not end folded under one cause, judged from its summary and the cloth's final node positions
(simulator truth, which only this benchmark and the fold judge see):

- ``simulator failure``: the episode ended on a cloth instability or without a final measurement;
- ``fold judged a miss``: the fold sequence ran and the judge rejected the result;
- ``fold step failed``: the fold sequence started and did not finish;
- ``gate shut on an undetected keypoint``: the cloth ended above the gate's coverage bar (S2, or
  the fabric's flat bar) and the fold never started;
- ``sleeve under the body`` / ``sleeve folded or twisted``: the T-shirt's body lies flat (its nodes
  within ``body_rms_m`` of the rigidly registered flat body) and a sleeve does not;
- ``corner turned under``: the towel's nodes away from its corners lie flat, a corner's do not;
- ``budget spent in flings``: half or more of the unfold actions were flings;
- ``other``.

Each filed episode's overhead image at its best coverage (the state it could not improve on) is
copied beside the record. Writes ``census.json`` and ``census.md`` into ``--out``.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from executive.seeds import DEVELOPMENT_SEEDS, development_seeds, split_of_all

CAUSES = ("simulator failure", "fold judged a miss", "fold step failed", "gate shut on an undetected keypoint",
          "sleeve under the body", "sleeve folded or twisted", "corner turned under", "budget spent in flings",
          "other")
EXIT_USAGE = 2


@dataclass(frozen=True)
class CensusConfig:
    s2: float = 0.8
    body_rms_m: float = 0.05  # the body counts as flat within this RMS of the registered flat body
    part_rms_m: float = 0.06  # a sleeve / corner counts as misplaced beyond this
    under_fraction: float = 0.2  # this share of a sleeve's nodes under the body: "under"
    corner_radius_m: float = 0.08


def _rigid_rms(src: np.ndarray, dst: np.ndarray, idx_fit: np.ndarray, idx_eval: np.ndarray) -> float:
    """RMS distance (xy) of ``idx_eval`` nodes after the rigid fit of the flat ``idx_fit`` nodes."""
    a, b = src[idx_fit, :2], dst[idx_fit, :2]
    ca, cb = a.mean(0), b.mean(0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, d]) @ u.T
    moved = (src[idx_eval, :2] - ca) @ r.T + cb
    return float(np.sqrt(np.mean(np.sum((moved - dst[idx_eval, :2]) ** 2, axis=1))))


def shape_cause(fabric: str, nodes_m: np.ndarray, flat_m: np.ndarray, cfg: CensusConfig) -> str | None:
    """The part-level cause from the final mesh, or None when the body itself is not flat."""
    if fabric == "tshirt":
        from sim.garments import TShirtSpec
        from sim.states import sleeve_under_fraction

        spec = TShirtSpec()
        half = spec.body_width_m / 2
        body = np.flatnonzero(np.abs(flat_m[:, 0]) < half - 0.03)
        if _rigid_rms(flat_m, nodes_m, body, body) > cfg.body_rms_m:
            return None
        worst = None
        for side, sign in (("left", -1.0), ("right", 1.0)):
            sleeve = np.flatnonzero(sign * flat_m[:, 0] > half + 0.05)
            rms = _rigid_rms(flat_m, nodes_m, body, sleeve)
            if rms > cfg.part_rms_m and (worst is None or rms > worst[1]):
                worst = (side, rms)
        if worst is None:
            return None
        under = sleeve_under_fraction(nodes_m, flat_m, spec, worst[0])
        return "sleeve under the body" if under >= cfg.under_fraction else "sleeve folded or twisted"
    corners = [np.argmin(np.sum((flat_m[:, :2] - c) ** 2, axis=1)) for c in
               (flat_m[:, :2].min(0), flat_m[:, :2].max(0),
                [flat_m[:, 0].min(), flat_m[:, 1].max()], [flat_m[:, 0].max(), flat_m[:, 1].min()])]
    near = np.zeros(len(flat_m), bool)
    for c in corners:
        near |= np.linalg.norm(flat_m[:, :2] - flat_m[c, :2], axis=1) < cfg.corner_radius_m
    core = np.flatnonzero(~near)
    if _rigid_rms(flat_m, nodes_m, core, core) > cfg.body_rms_m:
        return None
    for c in corners:
        idx = np.flatnonzero(np.linalg.norm(flat_m[:, :2] - flat_m[c, :2], axis=1) < cfg.corner_radius_m)
        if _rigid_rms(flat_m, nodes_m, core, idx) > cfg.part_rms_m:
            return "corner turned under"
    return None


def _gate_bar(summary: dict, cfg: CensusConfig) -> float:
    """The coverage the episode's gate needed: S2, or the fabric's flat bar where it ran with one."""
    from trees.gate import FlatGateConfig

    unfold = ((summary.get("provenance") or {}).get("config") or {}).get("unfold") or {}
    s2 = (unfold.get("policy") or {}).get("s2", cfg.s2)
    # a summary from before runs recorded their config ran with the default bars
    bars = (unfold.get("flat_gate") or {}).get("min_coverage") or dict(FlatGateConfig().min_coverage)
    return max(float(s2), float(bars.get(summary.get("fabric"), 0.0)))


def classify(summary: dict, trial_dir: Path, cfg: CensusConfig) -> str | None:
    """The cause an episode did not end folded (None: it ended folded)."""
    if summary.get("folded"):
        return None
    reason = (summary.get("failure_reason") or "") + " " + (summary.get("coverage_final_note") or "")
    if summary.get("coverage_final") is None or "nstable" in reason or "fell" in reason:
        return "simulator failure"
    if summary.get("fold_sequence_completed"):
        return "fold judged a miss"
    if summary.get("fold_actions", 0) > 0:
        return "fold step failed"
    if summary["coverage_final"] > _gate_bar(summary, cfg):
        return "gate shut on an undetected keypoint"
    npz = trial_dir / "final_cloth.npz"
    if npz.exists():
        data = np.load(npz)
        cause = shape_cause(summary.get("fabric", "towel"), data["nodes_m"], data["flat_nodes_m"], cfg)
        if cause is not None:
            return cause
    unfold = [r for r in summary.get("action_log", []) if r.get("executed") and r.get("phase") == "unfold"]
    if unfold and sum(r.get("primitive") == "fling" for r in unfold) * 2 >= len(unfold):
        return "budget spent in flings"
    return "other"


def stall_image(summary: dict, trial_dir: Path) -> Path | None:
    """The overhead image after the action that reached the episode's best coverage."""
    log = [r for r in summary.get("action_log", []) if r.get("executed")]
    best_i, best = 0, summary.get("coverage_initial") or 0.0
    for i, r in enumerate(log, 1):
        if (r.get("coverage_after") or 0.0) > best:
            best_i, best = i, r["coverage_after"]
    hits = sorted(trial_dir.glob(f"overhead_{best_i:02d}_*.png"))
    return hits[0] if hits else None


def census(trials: list[tuple[int, Path]], cfg: CensusConfig) -> dict:
    rows = {c: [] for c in CAUSES}
    folded, missing = [], []
    for seed, d in trials:
        p = d / "summary.json"
        if not p.exists():
            missing.append(seed)
            continue
        s = json.loads(p.read_text())
        cause = classify(s, d, cfg)
        if cause is None:
            folded.append(seed)
        else:
            rows[cause].append(seed)
    return {"folded": folded, "failed_to_run": missing, "causes": rows}


def markdown(result: dict, meta: dict) -> str:
    n = len(result["folded"]) + sum(len(v) for v in result["causes"].values())
    lines = [f"# Failure census: {meta['tree']} from {meta['init']}, {n} {meta['split']} seeds", "",
             f"Command: `{meta['command']}`", "",
             f"Commit: `{meta.get('commit')}`" if meta.get("commit") else
             "Commits the trials recorded: " + ", ".join(f"`{c[:8]}`" for c in meta.get("trial_commits", [])), "",
             "| cause | episodes | seeds |", "|---|---|---|",
             f"| folded | {len(result['folded'])} | {', '.join(map(str, result['folded']))} |"]
    for c in CAUSES:
        seeds = result["causes"][c]
        if seeds:
            lines.append(f"| {c} | {len(seeds)} | {', '.join(map(str, seeds))} |")
    if result["failed_to_run"]:
        lines.append(f"| failed to run | {len(result['failed_to_run'])} | "
                     f"{', '.join(map(str, result['failed_to_run']))} |")
    lines += ["", "Each filed episode's overhead image at its best coverage: `stall/<cause>/seed-<n>.png`.", ""]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m benchmarks.census", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fabric", choices=("towel", "tshirt"), default="tshirt")
    p.add_argument("--init", default="crumpled")
    p.add_argument("--seeds", type=int, default=10, help="how many development seeds")
    p.add_argument("--seed-start", type=int, default=DEVELOPMENT_SEEDS.start)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, required=True, help="trials and the census land here (resumable)")
    p.add_argument("--classify-only", action="store_true", help="classify the trials already there")
    p.add_argument("--no-restore", action="store_true", help="trials without the restore candidates (baseline)")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--render"]:  # census.md again from census.json alone
        if len(argv) != 2 or not Path(argv[1]).is_file():
            print("error: --render takes one census.json file", file=sys.stderr)
            return EXIT_USAGE
        data = json.loads(Path(argv[1]).read_text())
        md = markdown({k: data[k] for k in ("folded", "failed_to_run", "causes")}, data["meta"])
        Path(argv[1]).with_name("census.md").write_text(md)
        print(md)
        return 0
    a = build_parser().parse_args(argv)
    try:
        seeds = development_seeds(a.seeds, a.seed_start)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    if not a.classify_only:
        from executive.evaluate import main as evaluate

        eval_argv = ["--fabric", a.fabric, "--init", a.init, "--task", "fold", "--workers", str(a.workers),
                     "--seeds", ",".join(map(str, seeds)), "--out", str(a.out)]
        if a.no_restore:
            eval_argv.append("--no-restore")
        rc = evaluate(eval_argv)
        if rc != 0:
            return rc
    trial_root = a.out / "trials" / "multi"
    trials = [(s, trial_root / f"seed-{s}") for s in seeds]
    cfg = CensusConfig()
    result = census(trials, cfg)
    from executive.provenance import portable_argv

    commits = []
    for s in seeds:
        p = trial_root / f"seed-{s}" / "summary.json"
        c = (json.loads(p.read_text()).get("provenance") or {}).get("commit") if p.exists() else None
        if c is not None and c not in commits:
            commits.append(c)
    meta = {"tree": f"fold_{a.fabric}", "fabric": a.fabric, "init": a.init, "seeds": seeds,
            "split": split_of_all(seeds), "commit": commits[0] if len(commits) == 1 else None,
            "trial_commits": commits,
            "command": "python -m benchmarks.census " + " ".join(portable_argv(argv))}
    for cause, ss in result["causes"].items():
        for s in ss:
            d = trial_root / f"seed-{s}"
            img = stall_image(json.loads((d / "summary.json").read_text()), d)
            if img is not None:
                dest = a.out / "stall" / cause.replace(" ", "-") / f"seed-{s}.png"
                dest.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(img, dest)
    (a.out / "census.json").write_text(json.dumps({"meta": meta, **result}, indent=2))
    md = markdown(result, meta)
    (a.out / "census.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
