"""Kinematics-layer speed: ``python -m benchmarks.kinematics [--poses N] [--seed S]``.

Prints IK solves/s (warm: start 0.05 rad from a solution, as when tracking a nearby target; cold:
no start given, i.e. home posture then seeded random restarts), Ruckig microseconds per
synchronized 14-DoF plan (the full ``TrajectoryPlanner.plan`` including input and extrema checks,
and the bare ``Ruckig.calculate``), Cartesian-line planning milliseconds, and a clearance check.
Targets are FK images of random in-limit configurations whose tool lies over the cloth workspace.
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
from ruckig import InputParameter, Ruckig, Trajectory

from kinematics.clearance import ClearanceChecker
from kinematics.dls import DlsIK
from kinematics.dual_arm import DualArm
from kinematics.trajectory import TrajectoryPlanner


def workspace_targets(dual_arm: DualArm, n: int, rng: np.random.Generator):
    lo = np.maximum(dual_arm.q_lower_rad[:7], -np.pi)
    hi = np.minimum(dual_arm.q_upper_rad[:7], np.pi)
    out = []
    while len(out) < n:
        arm = dual_arm.ARMS[len(out) % 2]
        q = rng.uniform(lo, hi)
        pose = dual_arm.fk(arm, q)
        x, y, z = pose.position_m
        if abs(x) <= 0.4 and abs(y) <= 0.4 and 0.0 <= z <= 0.6:
            out.append((arm, q, pose))
    return out


def bench_ik(ik: DlsIK, targets, rng, warm: bool):
    inits = [q + rng.normal(0.0, 0.05, 7) if warm else None for _, q, _ in targets]
    t0 = time.perf_counter()
    results = [ik.solve(arm, pose, q0) for (arm, _, pose), q0 in zip(targets, inits)]
    dt = time.perf_counter() - t0
    ok = sum(r.success for r in results)
    iters = np.mean([r.iterations for r in results])
    return len(targets) / dt, ok / len(targets), iters


def grasp_q14(dual_arm, ik, left_xyz, right_xyz):
    q = []
    for arm, xyz in (("left", left_xyz), ("right", right_xyz)):
        r = ik.solve(arm, dual_arm.grasp_pose(arm, xyz), dual_arm.q_retract_rad[dual_arm.arm_slice(arm)])
        if not r.success:
            raise SystemExit(f"benchmark set-up: {arm} grasp at {xyz} unreachable: {r.reason}")
        q.append(r.q_rad)
    return np.concatenate(q)


def timed(fn, repeats: int) -> float:
    """Median seconds per call over ``repeats`` calls (median: the machine is shared)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=2000, help="IK targets per mode")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)

    arm = DualArm()
    ik = DlsIK(arm)
    planner = TrajectoryPlanner(arm, ik=ik)
    clearance = ClearanceChecker(arm)
    print(f"kinematics benchmark ({os.cpu_count()} CPUs, seed {args.seed})")

    targets = workspace_targets(arm, args.poses, rng)
    bench_ik(ik, targets[:50], rng, warm=True)  # warm-up: imports, allocator
    for mode in ("warm", "cold"):
        rate, success, iters = bench_ik(ik, targets, rng, warm=mode == "warm")
        print(f"IK {mode:4s}: {rate:8.0f} solves/s  success {success * 100:5.1f} %  "
              f"mean iterations {iters:5.1f}  ({len(targets)} targets)")

    goals = [grasp_q14(arm, ik, (rng.uniform(-0.35, -0.05), rng.uniform(-0.3, 0.3), rng.uniform(0.0, 0.3)),
                       (rng.uniform(0.05, 0.35), rng.uniform(-0.3, 0.3), rng.uniform(0.0, 0.3)))
             for _ in range(20)]
    starts = [arm.q_retract_rad] + goals[:-1]
    n_plans = 2000
    t0 = time.perf_counter()
    for k in range(n_plans):
        planner.plan(starts[k % 20], goals[k % 20])
    plan_us = (time.perf_counter() - t0) / n_plans * 1e6
    otg, inp = Ruckig(14), InputParameter(14)
    v, a, j = planner.limits.as_arrays14()
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = v.tolist(), a.tolist(), j.tolist()
    pairs = [(s.tolist(), g.tolist()) for s, g in zip(starts, goals)]
    t0 = time.perf_counter()
    for k in range(n_plans):
        inp.current_position, inp.target_position = pairs[k % 20]
        otg.calculate(inp, Trajectory(14))
    raw_us = (time.perf_counter() - t0) / n_plans * 1e6
    print(f"Ruckig 14-DoF: {plan_us:6.1f} us per TrajectoryPlanner.plan (checks included), "
          f"{raw_us:6.1f} us per bare Ruckig.calculate")

    q_grasp = grasp_q14(arm, ik, (-0.2, 0.1, 0.01), (0.2, -0.1, 0.01))
    lift = {"left": arm.grasp_pose("left", (-0.2, 0.1, 0.21)), "right": arm.grasp_pose("right", (0.2, -0.1, 0.21))}
    drag = {"left": arm.grasp_pose("left", (-0.3, 0.1, 0.05))}
    q_low = grasp_q14(arm, ik, (0.0, 0.1, 0.05), (0.2, -0.1, 0.01))
    lift_ms = timed(lambda: planner.plan_cartesian(q_grasp, lift), 30) * 1e3
    drag_ms = timed(lambda: planner.plan_cartesian(q_low, drag), 30) * 1e3
    traj = planner.plan_cartesian(q_grasp, lift)
    print(f"Cartesian line: {lift_ms:6.2f} ms for a 0.20 m two-arm lift ({traj.duration_s:.2f} s long), "
          f"{drag_ms:6.2f} ms for a 0.30 m one-arm drag")

    approach = planner.plan(arm.q_retract_rad, q_grasp)
    report = clearance.check(approach)
    check_ms = timed(lambda: clearance.check(approach), 30) * 1e3
    per_cfg_us = timed(lambda: clearance.min_distance_m(q_grasp), 200) * 1e6
    print(f"Clearance: {check_ms:6.2f} ms per check of a {approach.duration_s:.2f} s approach "
          f"({report.samples} samples, min {report.min_distance_m * 1000:.0f} mm), "
          f"{per_cfg_us:5.0f} us per configuration")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
