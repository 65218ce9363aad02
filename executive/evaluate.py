"""``python -m executive.evaluate``: repeated dry-run trials, the paper's way.

Each trial is one ``python -m executive.run`` episode (same code path a user runs) in its own
folder ``OUT/trials/<policy>/seed-<n>/``; a trial whose ``summary.json`` exists is not rerun, so an
interrupted evaluation resumes where it stopped. Trials run as Ray tasks (``executive.ray_runner``):
on a local cluster sized to this machine by default, or on the running cluster at ``--address``
(or ``RAY_ADDRESS``), at most ``--workers`` at once. Each worker runs its episode in a folder of its
own and returns the files; the driver writes them into the trial's folder as the trial finishes,
``summary.json`` last, so a folder with a summary is a complete trial and none is counted twice. A
trial whose worker process died more often than Ray retries it is reported as failed to run (and
runs again when the command is rerun). At the end ``results.json``, ``results.md`` (the paper's table
layout) and ``coverage_per_action.png`` are written from all the trials' summaries.

Seeds come from ``executive.seeds``: by default (or with ``--split development``) ``--trials``
development seeds from the first, to tune; with ``--split evaluation`` all evaluation seeds, to
report. ``results.json``'s ``meta`` names the seeds' split, the commit and weights that ran, and
every configuration field (``meta.provenance``, the same block as a run's ``summary.json``), and
``meta.runner`` the Ray cluster the trials ran on.

Exit codes: 0 the results were written (trials that failed to run are listed on stderr and counted
in ``results.json``), 2 bad usage, 3 Ray could not start a local cluster or join the one asked for,
130 Ctrl-C (finished trials are kept).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from executive.exit_codes import EXIT_INTERRUPTED, EXIT_TERMINATED
from executive.provenance import common_config, describe, portable_path
from executive.ray_runner import EXIT_RAY, Outcome, RayCluster, RayStartError, TrialInterrupted, run_tasks
from executive.seeds import DEVELOPMENT, DEVELOPMENT_SEEDS, EVALUATION, EVALUATION_SEEDS, development_seeds
from executive.weights import keypoint_weights_option
from kinematics.errors import ConfigError
from trees.config import PrimitivePolicyConfig

POLICIES = ("multi", "fling", "pp", "pd", "pp+pd")
POLICY_LABELS = {"multi": "Multi-primitive (Eq. 3 + Eq. 4)", "fling": "Fling", "pp": "P&P", "pd": "P&D",
                 "pp+pd": "P&P+P&D"}
INITS = ("crumpled", "mild", "tucked_sleeve", "flat", "half", "sleeve_over")
EXIT_USAGE = 2
SUMMARY = "summary.json"  # a trial folder holding one is a finished trial


@dataclass(frozen=True)
class TrialSpec:
    fabric: str
    init: str
    policy: str
    seed: int
    task: str  # "unfold" or "fold"
    max_actions: int
    s1: float
    out_dir: Path
    keypoint_weights: Path | None = None  # the learned keypoint detector (None: the geometric heuristic)
    no_restore: bool = False  # executive.run --no-restore: the outline policy's quasi-static candidates only

    @property
    def tree(self) -> str:
        return "unfold" if self.task == "unfold" else f"fold_{self.fabric}"

    def argv(self) -> list[str]:
        return ["--tree", self.tree, "--fabric", self.fabric, "--init", self.init, "--seed", str(self.seed),
                "--max-actions", str(self.max_actions), "--policy", self.policy, "--s1", str(self.s1),
                "--out", str(self.out_dir)] + (
                    ["--heuristic-keypoints"] if self.keypoint_weights is None
                    else ["--keypoint-weights", str(self.keypoint_weights)]) + (
                    ["--no-restore"] if self.no_restore else [])


def run_trial(spec: TrialSpec) -> dict:
    """Runs one episode in this (worker) process and returns its summary with the trial's spec."""
    from executive.run import default_services, main

    spec.out_dir.mkdir(parents=True, exist_ok=True)
    log = (spec.out_dir / "run.log").open("w", encoding="utf-8")
    t0 = time.perf_counter()
    try:
        services = replace(default_services(), emit=lambda line: print(line, file=log, flush=True))
        rc = main(spec.argv(), services)
    finally:
        log.close()
    summary_path = spec.out_dir / SUMMARY
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    return {"policy": spec.policy, "seed": spec.seed, "exit_code": rc, "trial_wall_s": time.perf_counter() - t0,
            **({"error": (spec.out_dir / "run.log").read_text()[-500:]} if not summary else {}), **summary}


def trial_task(spec: TrialSpec) -> dict:
    """One trial as a Ray task: the episode runs in a temporary folder on the worker's machine, and
    its files come back in the return value (``{"result", "files": {relative path: bytes}}``) for
    the driver to write with ``write_trial``. An episode stopped from outside raises
    ``TrialInterrupted`` so that Ray runs it again instead of it counting as a result."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="fabricfold-trial-") as tmp:
        # Same folder name as the trial's own, so the summary's command line names it the same way.
        local = replace(spec, out_dir=Path(tmp) / spec.out_dir.name)
        result = run_trial(local)
        if result["exit_code"] in (EXIT_INTERRUPTED, EXIT_TERMINATED):
            raise TrialInterrupted(f"{spec.policy} seed {spec.seed}: the episode exited {result['exit_code']}")
        files = {p.relative_to(local.out_dir).as_posix(): p.read_bytes()
                 for p in sorted(local.out_dir.rglob("*")) if p.is_file()}
    return {"result": {**result, "task_wall_s": time.perf_counter() - t0}, "files": files}


def write_trial(spec: TrialSpec, packed: dict) -> dict:
    """Writes a finished trial's files into ``spec.out_dir`` and returns its result. The summary is
    written last, through a rename, so a folder holding one is complete."""
    if spec.out_dir.exists():
        # Whatever is there is an unfinished attempt's: a summary would have kept the trial from running.
        shutil.rmtree(spec.out_dir)
    spec.out_dir.mkdir(parents=True)
    files = packed["files"]
    for rel, data in files.items():
        if rel != SUMMARY:
            path = spec.out_dir / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
    if SUMMARY in files:
        partial = spec.out_dir / f".{SUMMARY}.partial"
        partial.write_bytes(files[SUMMARY])
        os.replace(partial, spec.out_dir / SUMMARY)
    return packed["result"]


def load_done(spec: TrialSpec) -> dict | None:
    p = spec.out_dir / SUMMARY
    if not p.exists():
        return None
    return {"policy": spec.policy, "seed": spec.seed, "exit_code": None, **json.loads(p.read_text())}


def coverage_curve(summary: dict) -> list[float]:
    """Coverage before the first action, then after each executed action (refused plans moved nothing)."""
    initial = summary.get("coverage_initial")
    if initial is None:
        return []
    curve = [float(initial)]
    for rec in summary.get("action_log", []):
        if rec.get("executed", True) and rec.get("coverage_after") is not None:
            curve.append(float(rec["coverage_after"]))
    return curve


def coverage_after(curve: list[float], n_actions: int) -> float:
    """Coverage after ``n_actions`` actions; an episode that stopped earlier keeps its last value."""
    return curve[min(n_actions, len(curve) - 1)]


def _mean_std(values) -> tuple[float, float, int]:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    return (float(v.mean()) if v.size else float("nan"), float(v.std()) if v.size else float("nan"), int(v.size))


def unfolded_at_start(trial: dict) -> bool:
    """Whether an ``unfold`` trial's first observation already passed the gate (nothing to do: it
    measures the start state, not the policy). Fold-task trials are never counted as such."""
    return trial.get("tree") == "unfold" and trial.get("status") == "SUCCESS" and trial.get("attempts") == 0


def aggregate(trials: list[dict], after_n: int) -> dict:
    """Per-policy statistics; the ``acted_*`` ones leave out trials ``unfolded_at_start``."""
    out = {}
    for policy in sorted({t["policy"] for t in trials}, key=POLICIES.index):
        rows = [t for t in trials if t["policy"] == policy and t.get("coverage_final") is not None]
        row_curves = [coverage_curve(t) for t in rows]
        curves = [c for c in row_curves if c]
        folded = [bool(t.get("folded")) for t in rows]
        used: dict[str, int] = {}
        for t in rows:
            for rec in t.get("action_log", []):
                if rec.get("executed", True) and rec.get("phase") == "unfold":
                    used[rec["primitive"]] = used.get(rec["primitive"], 0) + 1
        m_final, s_final, n = _mean_std(t["coverage_final"] for t in rows)
        m_init, _, _ = _mean_std(t.get("coverage_initial") for t in rows)
        m_after, s_after, _ = _mean_std(coverage_after(c, after_n) for c in curves)
        unfolded = [t.get("coverage_after_unfold") or t["coverage_final"] for t in rows]
        m_unf, s_unf, _ = _mean_std(unfolded)
        acted = [(t, c) for t, c in zip(rows, row_curves) if c and not unfolded_at_start(t)]
        m_acted, s_acted, n_acted = _mean_std(coverage_after(c, after_n) for _, c in acted)
        out[policy] = {
            "trials": n, "failed_to_run": sum(1 for t in trials if t["policy"] == policy) - n,
            "coverage_initial_mean": m_init, "coverage_final_mean": m_final, "coverage_final_std": s_final,
            "coverage_unfolded_mean": m_unf, "coverage_unfolded_std": s_unf,
            f"coverage_after_{after_n}_mean": m_after, f"coverage_after_{after_n}_std": s_after,
            "fold_success_rate": (sum(folded) / len(folded)) if folded else float("nan"),
            "actions_mean": _mean_std(t.get("actions") for t in rows)[0],
            "wall_time_s_mean": _mean_std(t.get("wall_time_s") for t in rows)[0],
            "sim_time_s_mean": _mean_std(t.get("backend_time_s") for t in rows)[0],
            "primitives_used": used,
            "mean_curve": _mean_curve(curves),
            "acted_trials": n_acted, "acted_seeds": [t["seed"] for t, _ in acted],
            "acted_coverage_initial_mean": _mean_std(c[0] for _, c in acted)[0],
            f"acted_coverage_after_{after_n}_mean": m_acted, f"acted_coverage_after_{after_n}_std": s_acted,
        }
    return out


def _mean_curve(curves: list[list[float]], length: int | None = None) -> list[float]:
    if not curves:
        return []
    n = length or max(len(c) for c in curves)
    return [float(np.mean([coverage_after(c, i) for c in curves])) for i in range(n)]


def markdown_table(stats: dict, meta: dict, after_n: int) -> str:
    lines = [f"### {meta['fabric']} from `{meta['init']}` — task `{meta['task']}`, {meta['trials']} trials per "
             f"policy, at most {meta['max_actions']} actions, S1 = {meta['s1']}",
             "", f"| Policy | Trials | Initial cov. | Cov. after {after_n} | Final cov. | Unfolded cov. | Fold success | Actions | "
                 "Primitives used (unfold) | Sim s / trial | Wall s / trial |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for policy, s in stats.items():
        used = ", ".join(f"{k} {v}" for k, v in sorted(s["primitives_used"].items())) or "—"
        fold = "—" if meta["task"] == "unfold" else f"{s['fold_success_rate']:.2f}"
        lines.append(f"| {POLICY_LABELS[policy]} | {s['trials']} | {s['coverage_initial_mean']:.3f} | "
                     f"{s[f'coverage_after_{after_n}_mean']:.3f} ± {s[f'coverage_after_{after_n}_std']:.3f} | "
                     f"{s['coverage_final_mean']:.3f} ± {s['coverage_final_std']:.3f} | "
                     f"{s['coverage_unfolded_mean']:.3f} | {fold} | "
                     f"{s['actions_mean']:.1f} | {used} | {s['sim_time_s_mean']:.0f} | {s['wall_time_s_mean']:.0f} |")
    lines += ["", "Final cov. is measured after the last action (after folding, for the fold task); Unfolded cov. is "
              "the coverage when the fold sequence started (the final coverage if it never started)."]
    if any(s["acted_trials"] < s["trials"] for s in stats.values()):
        lines += ["", "Without the trials whose first observation already passed the gate (they took no action):", "",
                  f"| Policy | Trials | Initial cov. | Cov. after {after_n} |", "|---|---|---|---|"]
        for policy, s in stats.items():
            lines.append(f"| {POLICY_LABELS[policy]} | {s['acted_trials']} | {s['acted_coverage_initial_mean']:.3f} | "
                         f"{s[f'acted_coverage_after_{after_n}_mean']:.3f} ± {s[f'acted_coverage_after_{after_n}_std']:.3f} |")
    lines += ["", f"Command: `{meta['command']}`", "", provenance_line(meta), ""]
    return "\n".join(lines)


def _seed_ranges(seeds: list[int]) -> str:
    """``[9000, ..., 9024]`` -> ``"9000-9024"``; runs of consecutive seeds joined by commas."""
    parts, ordered = [], sorted(seeds)
    start = prev = None
    for s in ordered + [None]:
        if start is not None and s == prev + 1:
            prev = s
            continue
        if start is not None:
            parts.append(str(start) if start == prev else f"{start}-{prev}")
        start = prev = s
    return ", ".join(parts) or "none"


def provenance_line(meta: dict) -> str:
    """One line: the commit (and whether it had uncommitted changes), the seeds and their split."""
    commit = meta.get("commit")
    code = "commit unknown (not a git checkout)" if commit is None else f"commit `{commit[:12]}`" + (
        " with uncommitted changes" if meta.get("dirty") else "")
    others = [c for c in meta.get("trial_commits", []) if c != commit]
    if others:
        code += " (some trials ran at " + ", ".join(f"`{c[:12]}`" for c in others) + ")"
    seeds = meta.get("seeds") or []
    return f"Code: {code}; seeds {_seed_ranges(seeds)}: {meta.get('seed_split', 'unassigned')} split."


_COLOURS = [(200, 90, 0), (0, 140, 0), (0, 0, 200), (150, 0, 150), (0, 150, 200)]


def plot_curves(stats: dict, path: Path, title: str) -> Path:
    """Mean coverage after each action, one line per policy (OpenCV: no plotting dependency)."""
    w, h, m = 720, 420, 60
    img = np.full((h, w, 3), 255, np.uint8)
    n = max([len(s["mean_curve"]) for s in stats.values()] + [2]) - 1

    def xy(i, c):
        return int(m + i * (w - 2 * m - 120) / n), int(h - m - c * (h - 2 * m))

    cv2.rectangle(img, (m, m), (w - m - 120, h - m), (0, 0, 0), 1)
    for c in np.arange(0, 1.01, 0.2):
        cv2.putText(img, f"{c:.1f}", (14, xy(0, c)[1] + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    for i in range(0, n + 1, max(1, n // 10)):
        cv2.putText(img, str(i), (xy(i, 0)[0] - 4, h - m + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    for k, (policy, s) in enumerate(stats.items()):
        col = _COLOURS[k % len(_COLOURS)]
        pts = [xy(i, c) for i, c in enumerate(s["mean_curve"])]
        for a, b in zip(pts, pts[1:]):
            cv2.line(img, a, b, col, 2, cv2.LINE_AA)
        cv2.putText(img, POLICY_LABELS[policy].split(" (")[0], (w - m - 110, m + 18 + 18 * k),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, col, 1, cv2.LINE_AA)
    cv2.putText(img, title, (m, m - 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "actions", (w // 2 - 40, h - 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write {path}")
    return path


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m executive.evaluate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fabric", choices=("towel", "tshirt"), default="tshirt")
    p.add_argument("--init", choices=INITS, default="crumpled")
    p.add_argument("--policy", default="multi",
                   help="comma-separated primitive sets: " + ", ".join(POLICIES) + " (one table row each)")
    p.add_argument("--task", choices=("unfold", "fold"), default="fold",
                   help="unfold only (the coverage tables) or unfold + fold (fold success)")
    p.add_argument("--trials", type=int, default=None, help="trials per policy (default 25)")
    p.add_argument("--workers", type=int, default=None,
                   help="trials in flight at once (default: one per CPU of the Ray cluster; without "
                        "--address, a local cluster of this machine's cores, or of N CPUs)")
    p.add_argument("--address", default=None,
                   help="join the running Ray cluster at HOST:PORT (the head's `ray start --head` prints it; "
                        "'auto': the one started on this machine) instead of starting a local one; "
                        "default: $RAY_ADDRESS if set (docs/cluster.md)")
    p.add_argument("--split", choices=(DEVELOPMENT, EVALUATION), default=None,
                   help=f"{DEVELOPMENT}: --trials seeds from --seed-base, inside "
                        f"{DEVELOPMENT_SEEDS.start}-{DEVELOPMENT_SEEDS.stop - 1} (tuning); {EVALUATION}: all "
                        f"{len(EVALUATION_SEEDS)} seeds {EVALUATION_SEEDS.start}-{EVALUATION_SEEDS.stop - 1} "
                        "(reported results)")
    p.add_argument("--seed-base", type=int, default=None,
                   help=f"trial i uses seed seed_base + i (default {DEVELOPMENT_SEEDS.start}, the first "
                        "development seed)")
    p.add_argument("--seeds", default=None,
                   help="comma-separated seeds to run instead of --seed-base/--trials (e.g. the seeds whose "
                        "initial state meets a table's coverage condition)")
    p.add_argument("--max-actions", type=int, default=20)
    p.add_argument("--s1", type=float, default=0.65)
    p.add_argument("--after", type=int, default=5, help="also report coverage after this many actions")
    p.add_argument("--out", type=Path, default=None, help="default runs/eval-<fabric>-<init>-<task>/")
    p.add_argument("--keypoint-weights", type=Path, default=None,
                   help="keypoint UNet weights for every trial (default: the shipped perception/weights/keypoints_unet.pt)")
    p.add_argument("--no-restore", action="store_true",
                   help="every trial without the registered-outline restore candidates (executive.run --no-restore)")
    p.add_argument("--heuristic-keypoints", action="store_true",
                   help="every trial uses the geometric keypoint heuristic (the baseline) instead of the UNet")
    return p


def _validate(a) -> list[str]:
    policies = [x.strip() for x in a.policy.split(",") if x.strip()]
    bad = [x for x in policies if x not in POLICIES]
    if bad or not policies:
        raise ConfigError(f"unknown policy {bad or a.policy!r}; known: {', '.join(POLICIES)}")
    if a.init in ("tucked_sleeve", "sleeve_over") and a.fabric != "tshirt":
        raise ConfigError(f"--init {a.init} needs --fabric tshirt")
    PrimitivePolicyConfig(s1=a.s1)  # every trial would exit 2 on an S1 the policy rejects (e.g. S1 >= S2)
    for name in ("trials", "workers", "max_actions", "after"):
        if getattr(a, name) is not None and getattr(a, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(a, name)}")
    return policies


DEFAULT_TRIALS = 25


def _seeds(a) -> list[int]:
    if a.split is not None and a.seeds is not None:
        raise ConfigError("--split and --seeds exclude each other")
    if a.split == EVALUATION:
        if a.trials is not None or a.seed_base is not None:
            raise ConfigError(f"--split {EVALUATION} runs all {len(EVALUATION_SEEDS)} evaluation seeds; "
                              "leave out --trials and --seed-base")
        return list(EVALUATION_SEEDS)
    trials = DEFAULT_TRIALS if a.trials is None else a.trials
    base = DEVELOPMENT_SEEDS.start if a.seed_base is None else a.seed_base
    if a.split == DEVELOPMENT:
        try:
            return development_seeds(trials, start=base)
        except ValueError as e:
            raise ConfigError(str(e)) from None
    if a.seeds is None:
        if base < 0:
            raise ConfigError(f"--seed-base must be >= 0, got {base}")
        return [base + i for i in range(trials)]
    try:
        seeds = [int(x) for x in a.seeds.split(",") if x.strip()]
    except ValueError:
        raise ConfigError(f"--seeds must be comma-separated integers, got {a.seeds!r}") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ConfigError(f"--seeds must list distinct seeds >= 0, got {a.seeds!r}")
    return seeds


def trials_config(specs: list[TrialSpec]) -> dict:
    """Every ``TreeConfig`` field the trials run with, as ``executive.run`` parses their command
    lines; a field that differs between trials (the seed, the policy mode) is None. A trial's own
    ``summary.json`` has its exact configuration (with the cell's measured d0)."""
    from executive.run import parse_options

    return common_config(parse_options(s.argv()).config for s in specs)


def _trial_entry(result: dict) -> dict:
    """A trial's summary for ``results.json``: without the action log, and with only the commit of
    its provenance (the rest is the evaluation's own, in ``meta.provenance``)."""
    entry = {k: v for k, v in result.items() if k not in ("action_log", "provenance")}
    prov = result.get("provenance") or {}
    entry.update(commit=prov.get("commit"), dirty=prov.get("dirty"))
    return entry


def render(results_json: Path) -> str:
    """``results.md`` as the run wrote it, from its ``results.json`` alone (records are rerun, not
    edited: this is how a reader checks that the table and the numbers agree)."""
    data = json.loads(Path(results_json).read_text())
    meta = data["meta"]
    return markdown_table(data["policies"], meta, int(meta.get("after", 5)))


def trial_dir(out: Path, policy: str, seed: int) -> Path:
    return out / "trials" / policy.replace("+", "_") / f"seed-{seed}"


def _last_line(text: str) -> str:
    """A reason's last line: the error a run.log tail ends with, or a one-line reason as it is."""
    return (str(text).strip().splitlines() or [""])[-1][:200]


def _outcome_result(outcome: Outcome) -> dict:
    """The trial's result as ``results.json`` lists it; a trial that failed to run keeps the shape
    a crashed worker always had (no summary, ``exit_code`` None, the reason in ``error``)."""
    spec = outcome.item
    if not outcome.ok:
        return {"policy": spec.policy, "seed": spec.seed, "exit_code": None, "error": outcome.error,
                "dispatch_wall_s": outcome.wall_s}
    return {**write_trial(spec, outcome.value), "dispatch_wall_s": outcome.wall_s}


def _progress_line(k: int, n: int, spec: TrialSpec, r: dict) -> str:
    if r.get("error") is not None:
        return f"[{k}/{n}] {spec.policy} seed {spec.seed}: failed to run: {_last_line(r['error'])}"
    cov = r.get("coverage_final")
    return (f"[{k}/{n}] {spec.policy} seed {spec.seed}: coverage {'n/a' if cov is None else f'{cov:.3f}'} "
            f"folded {r.get('folded')} actions {r.get('actions')}")


def _run_on_ray(todo: list[TrialSpec], n_done: int, address: str | None, workers: int | None,
                results: list[dict]) -> dict:
    """Runs ``todo`` as Ray tasks, appending each result to ``results`` as it arrives (a Ctrl-C keeps
    those); returns ``meta.runner``: the cluster, its CPUs, Ray's start-up seconds, the cap."""
    # A local cluster of --workers CPUs: Ray then schedules no more trials than asked for, and an
    # unasked-for size follows the machine (ray.init's own default).
    with RayCluster(address, num_cpus=workers) as cluster:
        runner = cluster.describe()
        cap = workers or max(1, runner["cpus"])
        print(f"ray {runner['ray']}: {cluster.where} cluster, {runner['nodes']} node(s), {runner['cpus']} CPUs, up in "
              f"{runner['startup_s']:.1f} s; {len(todo)} trials, at most {cap} at once", file=sys.stderr)

        def on_result(outcome: Outcome) -> str:
            r = _outcome_result(outcome)
            results.append(r)
            return _progress_line(len(results) - n_done, len(todo), outcome.item, r)

        run_tasks(trial_task, todo, on_result, workers=cap, already_done=n_done,
                  name=lambda s: f"trial {s.policy} seed-{s.seed}")
    return {**runner, "workers": cap}


def render_command(argv: list[str], render_file, markdown_name: str = "results.md") -> int | None:
    """``--render results.json``: writes ``markdown_name`` beside the JSON from ``render_file(path)``
    alone and prints it; returns the exit code, or None when ``argv`` asks for something else."""
    if argv[:1] != ["--render"]:
        return None
    if len(argv) != 2 or not Path(argv[1]).is_file():
        print("error: --render takes one results.json file", file=sys.stderr)
        return EXIT_USAGE
    md = render_file(Path(argv[1]))
    Path(argv[1]).with_name(markdown_name).write_text(md)
    print(md)
    return 0


def write_record(folder: Path, data: dict, render_data) -> None:
    """``folder/results.json`` from ``data`` and ``folder/results.md`` from ``render_data`` of the
    JSON as read back (what ``render_command`` would render from the file), and says so."""
    folder.mkdir(parents=True, exist_ok=True)
    text = json.dumps(data, indent=1) + "\n"
    (folder / "results.json").write_text(text)
    (folder / "results.md").write_text(render_data(json.loads(text)))
    print(f"wrote {folder / 'results.json'} and results.md")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    rc = render_command(argv, render)
    if rc is not None:
        return rc
    a = build_parser().parse_args(argv)
    try:
        policies = _validate(a)
        seeds = _seeds(a)
        keypoint_weights = keypoint_weights_option(a.keypoint_weights, a.heuristic_keypoints)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    out = a.out or Path("runs") / f"eval-{a.fabric}-{a.init}-{a.task}"
    if keypoint_weights is not None and not keypoint_weights.is_file():
        print(f"error: keypoint detector weights file {str(keypoint_weights)!r} does not exist", file=sys.stderr)
        return EXIT_USAGE
    if keypoint_weights is not None:
        # Workers open it by this name; on a joined cluster their current folder is not ours.
        keypoint_weights = keypoint_weights.resolve()
    specs = [TrialSpec(a.fabric, a.init, pol, seed, a.task, a.max_actions, a.s1, trial_dir(out, pol, seed),
                       keypoint_weights, a.no_restore)
             for pol in policies for seed in seeds]
    try:
        config = trials_config(specs)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    # Taken before the trials start: the code and weights they are launched with.
    provenance = describe(config, sys.argv[1:] if argv is None else argv, "executive.evaluate", seeds,
                          {"keypoint_unet": keypoint_weights})
    done = [d for d in (load_done(s) for s in specs) if d is not None]
    todo = [s for s in specs if load_done(s) is None]
    print(f"{len(specs)} trials ({len(done)} already done) -> {out}", file=sys.stderr)
    results = list(done)
    runner = None
    if todo:
        try:
            runner = _run_on_ray(todo, len(done), a.address, a.workers, results)
        except RayStartError as e:
            print(f"error: {e}", file=sys.stderr)
            return EXIT_RAY
        except KeyboardInterrupt:
            print("interrupted: finished trials are kept; rerun the same command to resume", file=sys.stderr)
            return EXIT_INTERRUPTED
    failed = [r for r in results if r.get("error") is not None]
    if failed:
        print(f"{len(failed)} of {len(specs)} trials failed to run (rerun the same command to run them again):",
              file=sys.stderr)
        for r in failed:
            print(f"  {r['policy']} seed {r['seed']}: {_last_line(r['error'])}", file=sys.stderr)
    stats = aggregate(results, a.after)
    trial_commits = sorted({(r.get("provenance") or {}).get("commit") for r in results} - {None})
    meta = {"fabric": a.fabric, "init": a.init, "task": a.task, "trials": len(seeds), "seeds": seeds,
            "max_actions": a.max_actions, "s1": a.s1, "after": a.after,
            "seed_base": None if a.seeds is not None or a.split == EVALUATION else seeds[0],
            "keypoint_detector": "heuristic" if keypoint_weights is None else portable_path(keypoint_weights),
            "command": provenance["command"],
            # Shortcuts into the provenance block, for readers of a record.
            "seed_split": provenance["seed_split"], "commit": provenance["commit"], "dirty": provenance["dirty"],
            "weights": provenance["weights"], "config": provenance["config"],
            "trial_commits": trial_commits, "runner": runner, "provenance": provenance}
    (out / "results.json").write_text(json.dumps({"meta": meta, "policies": stats,
                                                  "trials": [_trial_entry(r) for r in results]},
                                                 indent=2, default=str))
    table = markdown_table(stats, meta, a.after)
    (out / "results.md").write_text(table)
    plot_curves(stats, out / "coverage_per_action.png", f"{a.fabric} from {a.init}: mean coverage per action")
    try:  # also writes the report of any trial that lacks one (trials resumed from before)
        from executive.html_report import write_table_report
        write_table_report(out)
    except Exception as e:  # noqa: BLE001
        print(f"report.html not written: {e!r}", file=sys.stderr)
    print(table)
    return 0


if __name__ == "__main__":
    # Through the module's real name: Ray pickles a task's function and the trials' specs by
    # reference to their module, which workers import as executive.evaluate, never as __main__.
    from executive.evaluate import main as _main

    sys.exit(_main())
