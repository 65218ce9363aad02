"""Executive-level speed: ``python -m benchmarks.executive [--fabric tshirt] [--decisions 20] [--ticks 400]``.

1. Decision latency per action, no physics: mask + coverage + keypoints (observe), Eq. 3/4 + grasp
   candidates (policy), and the chosen skill's plan (pixels -> IK -> Ruckig -> clearance), on the
   seeded dry-run states. The overhead render is timed apart: on the real cell the camera delivers
   the frame. Goal: <= 100 ms.
2. Executive tick overhead of the full tree with the trace visitor on: wall time of a tick minus the
   time spent inside the backend (physics stepping, rendering). Goal: <= 1 ms per tick.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import py_trees

from executive.cell import CellRequest, build_sim_cell
from executive.trace import TraceRecorder
from executive.weights import perception_for
from skills.base import SkillInputs
from trees.config import TreeConfig
from trees.deps import default_skill_leaves
from trees.grasps import to_skill_params
from trees.policy import choose_primitive
from trees.registry import factory
from trees.validity import ActionValidity, filter_valid


def _ms(samples):
    return f"median {statistics.median(samples) * 1e3:6.1f} ms, p90 {np.percentile(samples, 90) * 1e3:6.1f} ms"


def decision_latency(fabric: str, init: str, seeds, repeats: int) -> None:
    perception = perception_for(None, None)
    leaves = default_skill_leaves()
    config = TreeConfig()
    rng = np.random.default_rng(0)
    stages = {"render": [], "observe": [], "policy": [], "plan": [], "decision": []}
    outcomes = {"planned": 0, "no plan among candidates": 0}
    for seed in seeds:
        cell = build_sim_cell(CellRequest(fabric, init, seed), perception)
        try:
            world = cell.backend
            cfg = cell.tree_config(config, fabric)
            validity = ActionValidity.from_dual_arm(cell.setup_kwargs["dual_arm"], cfg.unfold.validity)
            skill_leaves = {p: leaves.for_primitive(p)(f"bench {p}", f"/bench/{p}") for p in
                            ("fling", "pick_place", "pick_drag")}
            for leaf in skill_leaves.values():
                leaf.setup(**cell.setup_kwargs)
            for _ in range(repeats):
                t0 = time.perf_counter()
                frame = world.capture("overhead")
                t1 = time.perf_counter()
                mask = perception.masker.mask(frame)
                cov = cell.setup_kwargs["coverage"].coverage(mask)
                kps = perception.detector.detect(frame, mask, fabric)
                t2 = time.perf_counter()
                choice = choose_primitive(cov, kps, frame.camera, cfg.unfold.pairs_for(fabric), rng,
                                          cfg.unfold.policy)
                # As trees.grasps.ChooseGrasps does: oversample, then keep the first k valid.
                k = cfg.unfold.grasp_candidates
                proposed = perception.grasp_policy.candidates(frame, mask, choice.primitive, keypoints=kps,
                                                              k=k * cfg.unfold.candidate_oversample)
                cands, _ = filter_valid(validity, frame, mask, proposed, k)
                t3 = time.perf_counter()
                planned = False
                for cand in cands:  # the tree's fallback: next-best candidate when a plan is refused
                    try:
                        skill_leaves[choice.primitive].plan(
                            SkillInputs(to_skill_params(cand), frame, mask, world.joint_positions_rad()))
                        planned = True
                        break
                    except Exception:  # noqa: BLE001 - a refused plan is part of the decision's cost
                        continue
                t4 = time.perf_counter()
                outcomes["planned" if planned else "no plan among candidates"] += 1
                for k, v in zip(stages, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t4 - t1)):
                    stages[k].append(v)
        finally:
            cell.close()
    print(f"decision latency, {fabric} from {init}, seeds {list(seeds)} x {repeats}:")
    for k, v in stages.items():
        label = {"render": "render (sim camera, not part of the decision)", "observe": "observe (mask, coverage, "
                 "keypoints)", "policy": "policy (Eq. 3/4 + grasp candidates + validity)", "plan": "skill plan (IK, Ruckig, "
                 "clearance, fallbacks)", "decision": "decision total (observe + policy + plan)"}[k]
        print(f"  {label:58s} {_ms(v)}")
    print(f"  outcomes: {outcomes}")


class _TimedBackend:
    """Forwards to the world and accumulates the time spent inside it."""

    def __init__(self, world):
        self._world = world
        self.inside_s = 0.0

    def __getattr__(self, name):
        attr = getattr(self._world, name)
        if not callable(attr):
            return attr

        def timed(*a, **kw):
            t0 = time.perf_counter()
            try:
                return attr(*a, **kw)
            finally:
                self.inside_s += time.perf_counter() - t0

        return timed

    @property
    def busy(self):
        return self._world.busy


def tick_overhead(fabric: str, init: str, seed: int, ticks: int) -> None:
    perception = perception_for(None, None)
    cell = build_sim_cell(CellRequest(fabric, init, seed), perception)
    try:
        timed = _TimedBackend(cell.backend)
        kwargs = dict(cell.setup_kwargs, backend=timed)
        root = factory(f"fold_{fabric}")(fabric=fabric, config=cell.tree_config(TreeConfig(), fabric),
                                         perception=perception)
        n_nodes = sum(1 for _ in root.iterate())
        tree = py_trees.trees.BehaviourTree(root)
        tree.setup(**kwargs)
        with tempfile.TemporaryDirectory() as tmp:
            trace = TraceRecorder(Path(tmp) / "trace.jsonl", clock=cell.backend.time_s)
            trace.attach(tree)
            overheads, totals = [], []
            for _ in range(ticks):
                timed.inside_s = 0.0
                t0 = time.perf_counter()
                tree.tick()
                dt = time.perf_counter() - t0
                totals.append(dt)
                overheads.append(dt - timed.inside_s)
                if tree.root.status in (py_trees.common.Status.SUCCESS, py_trees.common.Status.FAILURE):
                    break
            trace.close()
    finally:
        cell.close()
    ov = np.asarray(overheads)
    print(f"tick overhead, fold_{fabric} tree ({n_nodes} nodes) with the trace visitor, {len(ov)} ticks from {init}:")
    print(f"  executive + tree + trace (tick minus backend time): median {np.median(ov) * 1e3:.3f} ms, "
          f"p90 {np.percentile(ov, 90) * 1e3:.3f} ms, max {ov.max() * 1e3:.1f} ms "
          f"(max ticks include perception and skill planning)")
    print(f"  whole tick including physics: median {np.median(totals) * 1e3:.1f} ms")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m benchmarks.executive", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fabric", choices=("towel", "tshirt"), default="tshirt")
    p.add_argument("--init", default="crumpled")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--decisions", type=int, default=10, help="decisions per seed")
    p.add_argument("--ticks", type=int, default=400)
    a = p.parse_args(argv)
    decision_latency(a.fabric, a.init, a.seeds, a.decisions)
    tick_overhead(a.fabric, "mild", a.seeds[0], a.ticks)


if __name__ == "__main__":
    main()
