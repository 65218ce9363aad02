"""``python -m benchmarks.grasp_policy``: the learned grasp policy against the geometric baseline.

``--latency``: decision latency (views + value net + masked argmax + decoding, per primitive) of
the learned policy and of the geometric baseline on dry-run observations.

``--compare``: mean coverage after ``--actions`` actions on held-out seeds (0..N-1; collection
uses seeds from 1000), towel and T-shirt from the crumpled state. Both policies run through the same
loop, the unfold tree's rules: observe, Eq. 3 / Eq. 4 primitive choice
(``trees.policy.choose_primitive``, rng seeded by the trial seed), the policy's best-first
candidates; after a failed attempt (refused plan or missed grasp) the next untried candidate is
used without a new draw; only attempts whose skill moved the arms count as actions, and at most
``5 x --actions`` attempts are made. One JSON file per trial in ``--out``: rerunning resumes.
(Its actor turns candidates into skill parameters as the unfold tree does: an unfold pick & place
lifts 0.05 m.)

``--pp-lift``: the coverage one pick & place changes by, per carry height. For each towel seed of
``--init`` (default mild: a towel with a corner or an edge folded over or under), a fresh world
restores the state, the keypoint detector (``--keypoint-weights``, else the heuristic) and the
geometric policy give the best pick & place candidate as the unfold tree would, and it is run
once per ``--lifts`` value; mesh coverage (simulator ground truth) before and after settling.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

POLICIES = ("geometric", "learned")


@dataclass(frozen=True)
class Trial:
    fabric: str
    seed: int
    policy: str
    actions: int
    weights: str
    out: str

    @property
    def path(self) -> Path:
        return Path(self.out) / f"{self.policy}-{self.fabric}-seed{self.seed}.json"


def _policy(name: str, weights: str, threads: int = 1):
    from perception.grasping.geometric import GeometricGraspPolicy
    from perception.grasping.learned import ValueMapPolicy, ValueMapPolicyConfig

    if name == "geometric":
        return GeometricGraspPolicy()
    return ValueMapPolicy(weights, ValueMapPolicyConfig(threads=threads))


def run_trial(trial: Trial) -> dict:
    """One trial; a simulator failure (cloth explosion, fall-through) is stored as the trial's
    ``error`` and the trial is left out of the means (the summary counts such trials)."""
    from kinematics.errors import FabricFoldError

    try:
        return _run_trial(trial)
    except FabricFoldError as e:
        result = {**asdict(trial), "error": f"{type(e).__name__}: {e}"[:300]}
        trial.path.write_text(json.dumps(result, indent=1))
        return result


def _run_trial(trial: Trial) -> dict:
    import torch

    from executive.cell import CellRequest, build_sim_cell
    from learning.collect_grasps import DryRunActor
    from trees.config import TreeConfig
    from trees.deps import PerceptionKit, default_perception
    from trees.policy import choose_primitive

    torch.set_num_threads(1)
    base = default_perception()
    kit = PerceptionKit(base.masker, base.detector, _policy(trial.policy, trial.weights))
    t0 = time.perf_counter()
    cell = build_sim_cell(CellRequest(trial.fabric, "crumpled", trial.seed), kit)
    try:
        config = cell.tree_config(TreeConfig(), trial.fabric)
        pairs = config.unfold.same_side_pairs.get(trial.fabric, ())
        actor = DryRunActor(cell, kit, params_config=config.unfold.candidate_params)
        rng = np.random.default_rng(trial.seed)
        obs = actor.observe()
        curve, log, decide_s = [obs.coverage], [], []
        pending, last_failed, attempts = [], False, 0
        while len(curve) <= trial.actions and attempts < 5 * trial.actions:
            attempts += 1
            if not (last_failed and pending):
                keypoints = kit.detector.detect(obs.frame, obs.mask, trial.fabric)
                choice = choose_primitive(obs.coverage, keypoints, obs.frame.camera, pairs, rng, config.unfold.policy)
                td = time.perf_counter()
                pending = kit.grasp_policy.candidates(obs.frame, obs.mask, choice.primitive, keypoints=keypoints, k=5)
                decide_s.append(time.perf_counter() - td)
                if not pending:
                    log.append({"primitive": choice.primitive, "executed": False, "reason": "no valid candidate"})
                    last_failed = True
                    continue
            action = pending.pop(0)
            outcome, after = actor.execute(action, obs)
            log.append({"primitive": action.primitive, "executed": outcome.executed, "success": outcome.success,
                        "reason": outcome.reason[:120], "coverage_after": outcome.coverage_after})
            last_failed = not outcome.success
            if outcome.executed:
                if after is None:  # the cloth left the camera's view
                    curve.append(0.0)
                    break
                obs = after
                curve.append(obs.coverage)
        # an action budget spent on refused plans leaves the coverage where it was
        curve += [curve[-1]] * (trial.actions + 1 - len(curve))
        result = {**asdict(trial), "coverage_curve": curve, "coverage_final": curve[-1],
                  "mesh_coverage_final": cell.ground_truth_coverage(), "initial_mesh_coverage":
                  cell.initial_state.get("mesh_coverage"), "actions_log": log,
                  "decision_s_median": float(np.median(decide_s)) if decide_s else None,
                  "wall_s": time.perf_counter() - t0}
    finally:
        cell.close()
    trial.path.write_text(json.dumps(result, indent=1))
    return result


def compare(args) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    trials = [Trial(f, s, p, args.actions, str(args.weights), str(out)) for s in range(args.seeds)
              for f in args.fabrics for p in args.policies]
    todo = [t for t in trials if not t.path.exists()]
    print(f"{len(trials)} trials, {len(trials) - len(todo)} already done", flush=True)
    if todo:
        with ProcessPoolExecutor(args.workers) as pool:
            for r in pool.map(run_trial, todo):
                if "error" in r:
                    print(f"{r['policy']:9s} {r['fabric']:6s} seed {r['seed']:2d}: {r['error']}", flush=True)
                    continue
                print(f"{r['policy']:9s} {r['fabric']:6s} seed {r['seed']:2d}: coverage "
                      + " -> ".join(f"{c:.3f}" for c in r["coverage_curve"]) + f" ({r['wall_s']:.0f} s)", flush=True)
    print(summarise(out, trials))
    return 0


def summarise(out: Path, trials: list[Trial]) -> str:
    rows = ["| fabric | policy | seeds | coverage before | coverage after N (Eq. 1, mean ± std) "
            "| mesh coverage after |",
            "|---|---|---|---|---|---|"]
    by, errors = {}, []
    for t in trials:
        if t.path.exists():
            r = json.loads(t.path.read_text())
            if "error" in r:
                errors.append(f"{t.policy} {t.fabric} seed {t.seed}: {r['error'][:100]}")
            else:
                by.setdefault((t.fabric, t.policy), []).append(r)
    for (fabric, policy), rs in sorted(by.items()):
        final = np.array([r["coverage_final"] for r in rs])
        init = np.array([r["coverage_curve"][0] for r in rs])
        mesh = np.array([r["mesh_coverage_final"] for r in rs])
        rows.append(f"| {fabric} | {policy} | {len(rs)} (seeds {sorted(r['seed'] for r in rs)}) | {init.mean():.3f} | "
                    f"{final.mean():.3f} ± {final.std():.3f} | {mesh.mean():.3f} |")
    rows.append("")
    rows.append(f"Trials left out (simulator failure): {len(errors)}" + "".join(f"\n- {e}" for e in errors))
    rows.append("Paired on the seeds both policies finished (same initial states):")
    for fabric in sorted({f for f, _ in by}):
        runs = {p: {r["seed"]: r for r in by.get((fabric, p), [])} for p in POLICIES}
        common = sorted(set(runs["geometric"]) & set(runs["learned"]))
        if not common:
            rows.append(f"- {fabric}: no seed finished by both policies")
            continue
        g = np.array([runs["geometric"][s]["coverage_final"] for s in common])
        lrn = np.array([runs["learned"][s]["coverage_final"] for s in common])
        g0 = np.array([runs["geometric"][s]["coverage_curve"][0] for s in common])
        l0 = np.array([runs["learned"][s]["coverage_curve"][0] for s in common])
        rows.append(f"- {fabric}: {len(common)} seeds {common}: geometric {g.mean():.3f}, learned {lrn.mean():.3f} "
                    f"(learned - geometric {np.mean(lrn - g):+.3f}, learned better on {int(np.sum(lrn > g))}); "
                    f"initial coverage geometric {g0.mean():.3f} vs learned {l0.mean():.3f} (differs where the "
                    f"simulator regenerated a seed's state)")
    return "\n".join(rows)


def latency(args) -> int:
    import torch

    from executive.cell import CellRequest, build_sim_cell
    from perception.grasping.base import PRIMITIVES
    from trees.deps import default_perception

    torch.set_num_threads(args.threads)
    kit = default_perception()
    policies = {p: _policy(p, str(args.weights), args.threads) for p in args.policies}
    for fabric in args.fabrics:
        cell = build_sim_cell(CellRequest(fabric, "crumpled", 0), kit)
        try:
            frame = cell.backend.capture("overhead")
            mask = kit.masker.mask(frame)
        finally:
            cell.close()
        for name, pol in policies.items():
            for prim in PRIMITIVES:
                pol.candidates(frame, mask, prim, k=5)  # warm-up
                ts = []
                for _ in range(args.reps):
                    t = time.perf_counter()
                    pol.candidates(frame, mask, prim, k=5)
                    ts.append(time.perf_counter() - t)
                views = ""
                if name == "learned":
                    views = f", {len(pol.action_maps.rotations_rad(prim)) * len(pol.action_maps.scales)} views of " \
                            f"{pol.action_maps.view_px}^2"
                print(f"{fabric:6s} {name:9s} {prim:10s}: median {1000 * np.median(ts):7.1f} ms, "
                      f"min {1000 * min(ts):7.1f} ms over {args.reps} decisions "
                      f"({args.threads} torch thread(s){views})")
    return 0


def pp_lift(args) -> int:
    import py_trees

    from benchmarks.skills import make_rig, observe, run_leaf
    from executive.weights import perception_for
    from perception.grasping.geometric import GeometricGraspPolicy
    from perception.keypoints.ordering import missing_towel_corner
    from sim.states import InitialStates
    from skills.pick_place import PickPlace
    from trees.grasps import CandidateParamsConfig, to_skill_params

    detector = perception_for(args.keypoint_weights, None).detector
    policy = GeometricGraspPolicy()
    deltas: dict[tuple[str, float], list[float]] = {}
    for seed in range(args.seed_base, args.seed_base + args.seeds):
        for lift in args.lifts:
            rig = make_rig("towel")
            try:
                InitialStates().apply(rig.world, args.init, seed)
                before = rig.world.mesh_coverage()
                frame, mask = observe(rig.world)
                keypoints = detector.detect(frame, mask, "towel")
                kind = "missing-corner pull" if missing_towel_corner(keypoints) is not None else "outward pull"
                best = policy.candidates(frame, mask, "pick_place", keypoints, k=1)[0]
                py_trees.blackboard.Blackboard.set("/params/pp", to_skill_params(best, CandidateParamsConfig(lift)))
                status, result, wall_s = run_leaf(PickPlace("pick_place", "/params/pp"), rig)
                rig.world.settle(2.0)
                after = rig.world.mesh_coverage()
            finally:
                rig.close()
            deltas.setdefault((kind, lift), []).append(after - before)
            print(f"towel {args.init} seed {seed:4d} {kind:19s} lift {lift:.2f} m: coverage {before:.3f} -> "
                  f"{after:.3f} ({after - before:+.3f}){'' if result.success else ' FAILED ' + result.reason[:60]} "
                  f"({wall_s:.1f} s)", flush=True)
    print("\n| pull | lift (m) | n | mean delta | min | max |\n|---|---|---|---|---|---|")
    for (kind, lift), ds in sorted(deltas.items()):
        print(f"| {kind} | {lift:.2f} | {len(ds)} | {np.mean(ds):+.3f} | {min(ds):+.3f} | {max(ds):+.3f} |")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.grasp_policy", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--latency", action="store_true")
    p.add_argument("--compare", action="store_true")
    p.add_argument("--pp-lift", action="store_true")
    p.add_argument("--lifts", type=float, nargs="+", default=[0.18, 0.05])
    p.add_argument("--init", default="mild")
    p.add_argument("--seed-base", type=int, default=0)
    p.add_argument("--keypoint-weights", type=Path, default=None)
    p.add_argument("--weights", type=Path, default=Path("perception/weights/grasp_value.pt"))
    p.add_argument("--policies", nargs="+", choices=POLICIES, default=list(POLICIES))
    p.add_argument("--fabrics", nargs="+", choices=("towel", "tshirt"), default=["towel", "tshirt"])
    p.add_argument("--seeds", type=int, default=20, help="held-out seeds 0..N-1")
    p.add_argument("--actions", type=int, default=5)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--reps", type=int, default=10)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("runs/grasp_policy_compare"))
    args = p.parse_args(argv)
    if not (args.latency or args.compare or args.pp_lift):
        p.error("choose --latency, --compare and/or --pp-lift")
    rc = 0
    if args.latency:
        rc |= latency(args)
    if args.compare:
        rc |= compare(args)
    if args.pp_lift:
        rc |= pp_lift(args)
    return rc


if __name__ == "__main__":
    sys.exit(main())
