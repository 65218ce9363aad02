"""Full dry-run episodes: ``python -m benchmarks.executive_episodes [--trees fold_tshirt fold_towel]
[--init crumpled] [--seeds 0 1 2 3 4] [--out runs/bench]``.

Runs ``python -m executive.run`` in-process once per (tree, seed), sequentially, and prints one
row per episode from its ``summary.json``: status, measured coverage initial -> final, the
simulator's mesh coverage, folded (fold sequence completed and accepted by the fold judge),
actions (executed) / refused plans, wall and simulated seconds, and the failure reason.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from executive.run import default_services, main


def _row(tree: str, seed: int, rc: int, summary: dict | None, wall_s: float) -> str:
    if summary is None:
        return f"{tree:12s} seed {seed}: exit {rc}, no summary ({wall_s:.1f} s)"
    def fmt(c):
        return "  ?  " if c is None else f"{c:.3f}"

    return (f"{tree:12s} seed {seed}: {summary['status']:8s} coverage {fmt(summary['coverage_initial'])}"
            f" -> {fmt(summary['coverage_final'])} (mesh {fmt(summary['mesh_coverage_final'])}), "
            f"folded {'yes' if summary['folded'] else 'no '}, {summary['actions']:2d} actions "
            f"+ {summary['refused_attempts']:2d} refused, {summary['wall_time_s']:6.1f} s wall "
            f"(+{summary['setup_wall_time_s']:.1f} s setup), {summary['backend_time_s']:6.1f} s sim"
            + (f" | {summary['failure_reason'][:150]}" if summary["failure_reason"] else ""))


def run(trees, init: str, seeds, out: Path, max_actions: int | None) -> list[str]:
    rows = []
    for tree in trees:
        for seed in seeds:
            folder = out / f"{tree}-{init}-{seed}"
            argv = ["--tree", tree, "--init", init, "--seed", str(seed), "--out", str(folder)]
            if max_actions is not None:
                argv += ["--max-actions", str(max_actions)]
            t0 = time.perf_counter()
            rc = main(argv, services=default_services())
            path = folder / "summary.json"
            summary = json.loads(path.read_text()) if path.exists() else None
            rows.append(_row(tree, seed, rc, summary, time.perf_counter() - t0))
            print(rows[-1], flush=True)
    return rows


def cli(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m benchmarks.executive_episodes", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--trees", nargs="+", default=["fold_tshirt", "fold_towel"])
    p.add_argument("--init", default="crumpled")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    p.add_argument("--max-actions", type=int, default=None)
    p.add_argument("--out", type=Path, default=Path("runs") / "bench")
    a = p.parse_args(argv)
    rows = run(a.trees, a.init, a.seeds, a.out, a.max_actions)
    print("\n".join(["", "== summary =="] + rows))


if __name__ == "__main__":
    cli()
