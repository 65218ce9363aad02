"""Perception latency and coverage agreement: ``python -m benchmarks.perception [--coverage-states 10]``.

Latency (median ms over ``--repeats`` calls, on frames rendered by the pybullet world): fabric mask,
Eq. 1 and footprint coverage, heuristic keypoints, geometric grasp candidates, and the UNet
keypoint detector (crop + net + decoding, bf16 and fp32) when its weights exist.
Coverage agreement: image coverage against the simulator's mesh coverage on seeded states
(flat / mild / crumpled, towel and T-shirt), mean and max absolute difference.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from kinematics.errors import FabricFoldError
from perception.coverage import CoverageEstimator, FootprintCoverageEstimator
from perception.grasping.geometric import GeometricGraspPolicy
from perception.keypoints.heuristic import HeuristicKeypointDetector
from perception.keypoints.unet import DEFAULT_WEIGHTS, UNetKeypointDetector
from perception.mask import FabricMasker


def _median_ms(fn, repeats: int) -> float:
    fn()  # warm-up (caches, lazy init)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1000 * statistics.median(ts)


def _park_arms(world) -> None:
    """Both arms turned away from the table: at home they hang over the cloth in the overhead view."""
    q = world.dual_arm.q_home_rad.copy()
    q[0] += math.pi
    q[7] += math.pi
    world.set_joint_positions_rad(q)


def _world(kind: str):
    from sim import PybulletWorld, WorldConfig, default_spec

    world = PybulletWorld(WorldConfig(garment=default_spec(kind)))
    _park_arms(world)
    return world


def _state(world, name: str, seed: int) -> float:
    """Put the world in the simulator's seeded state (disk-cached by ``sim.states``); its mesh coverage."""
    from sim.states import InitialStates

    InitialStates().apply(world, name, seed)  # ends with physics steps, so the renderer is up to date
    return world.mesh_coverage()


def latency(repeats: int, weights: Path, threads: int) -> None:
    masker = FabricMasker()
    heuristic = HeuristicKeypointDetector()
    policy = GeometricGraspPolicy()
    unet = None
    if weights.is_file():
        unet = {"bf16": UNetKeypointDetector(weights, bf16=True), "fp32": UNetKeypointDetector(weights, bf16=False)}
    torch.set_num_threads(threads)
    for kind in ("towel", "tshirt"):
        world = _world(kind)
        try:
            _state(world, "mild", 0)
            frame = world.capture("overhead")
            est = CoverageEstimator.from_flat_area(world.garment.flat_area_m2, frame.camera)
            foot = FootprintCoverageEstimator(world.garment.flat_area_m2)
        finally:
            world.close()
        mask = masker.mask(frame)
        rows = {
            "mask": _median_ms(lambda: masker.mask(frame), repeats),
            "mask + Eq.1 coverage": _median_ms(lambda: est.coverage(masker.mask(frame)), repeats),
            "footprint coverage (given mask)": _median_ms(lambda: foot.coverage(frame, mask), repeats),
            "heuristic keypoints (given mask)": _median_ms(lambda: heuristic.detect(frame, mask, kind), repeats),
        }
        for prim in ("fling", "pick_place", "pick_drag"):
            rows[f"geometric grasps {prim}"] = _median_ms(lambda: policy.candidates(frame, mask, prim), repeats)
        if unet:
            for k, det in unet.items():
                rows[f"UNet keypoints {k} (given mask)"] = _median_ms(lambda: det.detect(frame, mask, kind), repeats)
        else:
            rows["UNet keypoints"] = float("nan")
        print(f"{kind}: ({frame.camera.width_px}x{frame.camera.height_px}, {int(mask.sum())} mask px)")
        for name, ms in rows.items():
            print(f"  {name:36s} {ms:7.2f} ms" + ("  (no weights at %s)" % weights if math.isnan(ms) else ""))


def coverage_agreement(n_states: int) -> None:
    masker = FabricMasker()
    for kind in ("towel", "tshirt"):
        # the executive's reference: a flat capture in a world of its own (executive.cell)
        calib = _world(kind)
        try:
            calib.settle(1.0)
            flat_capture = CoverageEstimator.from_flat_mask(masker.mask(calib.capture("overhead")))
        finally:
            calib.close()
        world = _world(kind)
        rows = []
        try:
            names = ("flat", "mild", "crumpled")
            for i in range(n_states):
                name = names[i % len(names)]
                try:
                    mesh = _state(world, name, 1000 + i)
                except FabricFoldError as e:
                    print(f"  {kind} {name} seed {1000 + i}: state failed: {e}")
                    continue
                frame = world.capture("overhead")
                m = masker.mask(frame, allow_empty=True)
                eq1 = CoverageEstimator.from_flat_area(world.garment.flat_area_m2, frame.camera).coverage(m)
                fp = FootprintCoverageEstimator(world.garment.flat_area_m2).coverage(frame, m)
                seg = frame.segmentation == world.cloth_body_id if frame.segmentation is not None else None
                iou = float((seg & m).sum() / max((seg | m).sum(), 1)) if seg is not None else float("nan")
                rows.append((name, mesh, eq1, fp, iou, flat_capture.coverage(m)))
        finally:
            world.close()
        if not rows:
            continue
        a = np.array([r[1:] for r in rows])
        e1, ef, ec = np.abs(a[:, 1] - a[:, 0]), np.abs(a[:, 2] - a[:, 0]), np.abs(a[:, 4] - a[:, 0])
        print(f"{kind}: {len(rows)} states, mesh coverage {a[:, 0].min():.2f}-{a[:, 0].max():.2f}")
        print(f"  Eq.1 (flat-area reference) |image - mesh|: mean {e1.mean():.3f}, max {e1.max():.3f}")
        print(f"  Eq.1 (flat-capture reference, the executive's) |image - mesh|: mean {ec.mean():.3f}, "
              f"max {ec.max():.3f}")
        print(f"  footprint (depth-weighted)  |image - mesh|: mean {ef.mean():.3f}, max {ef.max():.3f}")
        print(f"  mask vs simulator segmentation IoU: mean {np.nanmean(a[:, 3]):.3f}, min {np.nanmin(a[:, 3]):.3f}")
        for name in sorted({r[0] for r in rows}):
            sel = np.array([r[0] == name for r in rows])
            print(f"    {name:9s} n={sel.sum():2d}  Eq.1 err mean {e1[sel].mean():.3f} (flat capture "
                  f"{ec[sel].mean():.3f})  footprint err mean {ef[sel].mean():.3f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.perception", description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS)
    ap.add_argument("--coverage-states", type=int, default=6, help="seeded states per garment (0: skip)")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (1 is faster on a loaded machine)")
    ap.add_argument("--no-latency", action="store_true")
    args = ap.parse_args(argv)
    print(f"torch threads {args.threads}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    if not args.no_latency:
        latency(args.repeats, args.weights, args.threads)
    if args.coverage_states > 0:
        coverage_agreement(args.coverage_states)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
