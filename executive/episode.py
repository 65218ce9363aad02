"""One episode end to end: build the cell and the tree, dump the tree, tick it with the trace, the
progress reporter and the recorder (``--rerun``) attached, measure the final coverage, write the
report files."""
from __future__ import annotations

import time
from dataclasses import asdict

import numpy as np
import py_trees

from executive.exit_codes import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
from executive.loop import LoopConfig, run_loop
from executive.progress import ProgressReporter
from executive.provenance import describe
from executive.report import plot_coverage, write_summary, write_tree_dumps
from executive.trace import TraceRecorder
from kinematics.errors import FabricFoldError
from trees.keys import FAILURE_REASON_KEY, FOLDED_KEY
from trees.registry import factory



def _build_tree(options, perception, leaves_fn, config):
    # The blackboard is process-global: an episode starts from an empty one (before its clients
    # are created), so that a second episode in the same process sees no stale observation.
    py_trees.blackboard.Blackboard.clear()
    leaves = leaves_fn() if leaves_fn is not None else None
    return factory(options.tree)(fabric=options.fabric, config=config, leaves=leaves, perception=perception)


def _measure(cell, perception) -> tuple[float, np.ndarray]:
    frame = cell.backend.capture("overhead")
    mask = perception.masker.mask(frame)
    return float(cell.setup_kwargs["coverage"].coverage(mask)), frame.rgb


def run_episode(options, perception, services) -> int:
    emit = services.emit
    out = options.out_dir
    out.mkdir(parents=True, exist_ok=True)
    if options.dump_only:
        root = _build_tree(options, perception, services.leaves, options.config)
        files = write_tree_dumps(root, out)
        emit(f"tree {options.tree!r} ({options.fabric}): wrote " + ", ".join(str(p) for p in files.values()))
        return EXIT_OK

    wall0 = time.perf_counter()
    try:
        cell = services.cell(options, perception)
    except KeyboardInterrupt:
        emit("interrupted while building the cell")
        return EXIT_INTERRUPTED
    setup_wall_s = time.perf_counter() - wall0
    try:
        with services.recorder(options, cell) as recorder:
            return _run(options, perception, services, cell, setup_wall_s, recorder)
    finally:
        cell.close()


def _run(options, perception, services, cell, setup_wall_s, recorder) -> int:
    emit, out, backend = services.emit, options.out_dir, cell.backend
    config = cell.tree_config(options.config, options.fabric)
    root = _build_tree(options, perception, services.leaves, config)
    dumps = write_tree_dumps(root, out)
    tree = py_trees.trees.BehaviourTree(root)
    progress = ProgressReporter(out, emit)

    def listener(count, frame, mask, coverage, keypoints):
        progress.on_observation(count, frame, mask, coverage, keypoints)
        recorder.on_observation(count, frame, mask, coverage, keypoints)
        if cell.save_ground_truth is not None:
            # the cloth as this observation saw it: a start state for --init-file (simulator truth)
            cell.save_ground_truth(out / f"cloth_{count:02d}.npz")

    def on_tick(tree):
        progress.on_tick(tree)
        recorder.on_tick(tree)

    tree.setup(observation_listener=listener, **cell.setup_kwargs)
    trace = TraceRecorder(out / "trace.jsonl", clock=backend.time_s)
    trace.attach(tree)
    emit(f"{options.tree}: {options.fabric} from {options.init} (seed {options.seed}), "
         f"initial mesh coverage {cell.initial_state.get('mesh_coverage', float('nan')):.3f}")
    try:
        result = run_loop(tree, backend, LoopConfig(), on_tick=on_tick)
    finally:
        trace.flush()
    if result.interrupted:
        trace.write_event("interrupted", ticks=result.ticks)
    trace.close()

    storage = py_trees.blackboard.Blackboard.storage
    final_note = ""
    try:
        final_coverage, final_rgb = _measure(cell, perception)
    except KeyboardInterrupt:
        final_coverage, final_rgb, final_note = None, None, "interrupted before the final measurement"
    except FabricFoldError as e:  # e.g. the cloth left the camera's view: no mask to measure
        final_coverage, final_rgb, final_note = None, None, f"final measurement failed: {e}"
    progress.finish(final_coverage, final_rgb)
    recorder.finish(final_coverage, final_rgb)
    rows = progress.rows
    initial = progress.observations.get(1, (None,))[0]
    coverages = [initial] + [r.coverage_after for r in rows] if initial is not None else []
    files = {k: p.name for k, p in dumps.items()}
    files["trace"] = "trace.jsonl"
    if coverages and all(c is not None for c in coverages):
        plot_coverage(coverages, [r.success for r in rows], out / "coverage.png", config.unfold.policy.s1,
                      config.unfold.policy.s2)
        files["coverage_plot"] = "coverage.png"
    if cell.save_ground_truth is not None and final_coverage is not None:
        cell.save_ground_truth(out / "final_cloth.npz")
        files["final_cloth"] = "final_cloth.npz"
    sequence_done = bool(storage.get(FOLDED_KEY, False))
    verdict = cell.judge_fold() if (sequence_done and cell.judge_fold is not None) else None
    # "Folded" needs the whole fold sequence to have run and, where the cell can judge the result
    # (the simulator's ground truth), the judge to accept it.
    folded = sequence_done and (verdict is None or bool(verdict.success))
    executed = [r for r in rows if r.executed]
    unfold_rows = [r for r in executed if r.phase == "unfold"]
    fold_rows = [r for r in rows if r.phase == "fold"]
    summary = {
        "tree": options.tree, "fabric": options.fabric, "init": options.init, "seed": options.seed,
        "status": result.status, "folded": folded, "fold_sequence_completed": sequence_done,
        "fold_verdict": None if verdict is None else asdict(verdict),
        "failure_reason": storage.get(FAILURE_REASON_KEY, "") if result.status != "SUCCESS" else "",
        "coverage_initial": initial, "coverage_final": final_coverage, "coverage_final_note": final_note,
        "coverage_after_unfold": (fold_rows[0].coverage_before if fold_rows else None),
        "mesh_coverage_final": cell.ground_truth_coverage() if cell.ground_truth_coverage else None,
        "actions": len(executed), "actions_succeeded": sum(r.success for r in executed),
        "attempts": len(rows), "refused_attempts": len(rows) - len(executed),
        "unfold_actions": len(unfold_rows), "fold_actions": sum(r.executed for r in fold_rows),
        "wall_time_s": result.wall_time_s, "setup_wall_time_s": setup_wall_s,
        "backend_time_s": result.backend_time_s, "ticks": result.ticks,
        "initial_state": cell.initial_state, "calibration": asdict(cell.calibration),
        # The headline options; provenance.config has every TreeConfig field as it ran.
        "config": {"policy": config.unfold.policy.mode, "s1": config.unfold.policy.s1,
                   "s2": config.unfold.policy.s2,
                   "max_actions": config.unfold.max_actions, "seed": config.seed, "park": options.park},
        "provenance": describe(config, options.argv, "executive.run", [options.seed],
                               {"keypoint_unet": options.keypoint_weights, "grasp_value": options.grasp_weights},
                               garment=cell.garment),
        # every executed control step against the joint limits and clearance (skills.monitor)
        "motion_monitor": cell.backend.summary() if hasattr(cell.backend, "steps_checked") else None,
        "perception": {"detector": getattr(perception.detector, "name", type(perception.detector).__name__),
                       "grasp_policy": getattr(perception.grasp_policy, "name",
                                               type(perception.grasp_policy).__name__)},
        "action_log": [asdict(r) for r in rows], "files": files,
    }
    write_summary(summary, out / "summary.json")
    try:  # the page is for people to look at: failing to draw it must not fail the episode
        from executive.html_report import write_report
        write_report(out)
    except Exception as e:  # noqa: BLE001
        emit(f"report.html not written: {e!r}")

    def fmt(c):
        return "?" if c is None else f"{c:.3f}"

    judged = f" (judge: {verdict.reason or 'ok'})" if verdict is not None else ""
    reason = f"; reason: {summary['failure_reason']}" if summary["failure_reason"] else ""
    emit(f"summary: {result.status}, coverage {fmt(initial)} -> {fmt(final_coverage)}, "
         f"folded {'yes' if folded else 'no'}{judged}, {len(executed)} actions "
         f"({len(rows) - len(executed)} refused plans), {result.wall_time_s:.1f} s wall "
         f"({setup_wall_s:.1f} s setup), {result.backend_time_s:.1f} s simulated{reason} -> {out}")
    if result.interrupted:
        return EXIT_INTERRUPTED
    return EXIT_OK if result.status == "SUCCESS" else EXIT_FAILED
