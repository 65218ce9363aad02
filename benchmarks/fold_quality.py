"""Fold quality by the judge, with where the residual sits: ``python -m benchmarks.fold_quality
[--tree fold_towel] [--init flat] [--seeds 0 1 2] [--keypoint-weights W] [--out runs/fold_quality]``.

Runs ``python -m executive.run`` in-process once per seed (sequentially: one simulation at a
time), keeps the cloth's node positions (``nodes.npz`` in each episode folder: ``nodes`` at the
end, ``observed`` at every overhead capture, ``released`` at every release, ``moves`` at the
start of every arm trajectory; ``flat`` and the keypoint node indices) and prints,
per seed, the judge's verdict and the residual to the judge's best ideal split by layer: the nodes
each ideal fold carried over (``c``) or left in place (``-``), in fold order. For every layer: node
count, mean distance, and the mean residual vector across / along the *first* fold line (cm,
+across = toward the side that fold carried over from). A layer offset shows as a large mean
vector; a crumpled layer as a large distance with a small mean vector.

``--fold-set`` / ``--plan-set`` override ``FoldConfig`` / the garment's fold-plan config for a
sweep (e.g. ``--fold-set arc_span_fraction=0.75``, a circular arc that ends short of the place).
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from executive.fold_judge import (_signed_side, ideal_folded_xy, rigid_align_2d, towel_fold_lines,
                                  tshirt_fold_lines)
from executive.episode import run_episode
from executive.run import default_services, parse_options
from skills.config import FoldConfig
from trees.deps import default_skill_leaves


@dataclass(frozen=True)
class LayerResidual:
    layer: str
    n_nodes: int
    mean_distance_m: float
    across_first_m: float
    along_first_m: float


def layer_residuals(nodes_m: np.ndarray, flat_m: np.ndarray, keypoints: dict, kind: str) -> list[LayerResidual]:
    """The judge's best ideal (same choice rule) and its residual grouped by layer."""
    variants = (towel_fold_lines if kind == "towel" else tshirt_fold_lines)(flat_m[:, :2], keypoints)
    cur = np.asarray(nodes_m, float)[:, :2]
    best = None
    for folds in variants:
        ideal = ideal_folded_xy(flat_m, folds)
        aligned = rigid_align_2d(cur, ideal)
        d = float(np.linalg.norm(aligned - ideal, axis=1).mean())
        if best is None or d < best[0]:
            best = (d, folds, ideal, aligned)
    _, folds, ideal, aligned = best
    # Which folds carried each node: replay the ideal fold by fold.
    xy = np.asarray(flat_m, float)[:, :2].copy()
    carried = []
    for f in folds:
        carried.append(_signed_side(xy, f) * f.side > 0)
        xy = ideal_folded_xy(xy, [f])
    first = folds[0]
    d = np.asarray(first.direction, float) / np.linalg.norm(first.direction)
    # After the first fold the carried nodes lie on its -side; "+across" points back toward +side
    # (the first fold's carried side, before all later folds moved the frame).
    normal = np.array([-d[1], d[0]]) * first.side
    res = aligned - ideal
    out = []
    keys = np.stack(carried, axis=1)
    for pattern in sorted({tuple(k) for k in keys}, reverse=True):
        sel = np.all(keys == np.array(pattern), axis=1)
        r = res[sel]
        out.append(LayerResidual("".join("c" if c else "-" for c in pattern), int(sel.sum()),
                                 float(np.linalg.norm(r, axis=1).mean()), float((r @ normal).mean()),
                                 float((r @ d).mean())))
    return out


def _parse_overrides(pairs: list[str], what: str) -> dict:
    """``name=value`` pairs; a value is a float, comma-separated floats (a tuple), else a string."""
    out = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep:
            raise SystemExit(f"{what} override {pair!r} is not name=value")
        try:
            parts = [float(v) for v in value.split(",")]
        except ValueError:
            out[name] = value
            continue
        out[name] = tuple(parts) if "," in value else parts[0]
    return out


def keep_nodes_before(backend, method: str, when) -> list:
    """Wrap ``backend.<method>`` so each call for which ``when(*args)`` holds first appends the
    cloth's nodes to the returned list."""
    kept, original = [], getattr(backend, method)

    def wrapped(*args, **kwargs):
        if when(*args, **kwargs):
            kept.append(backend.cloth_nodes_m())
        return original(*args, **kwargs)
    setattr(backend, method, wrapped)
    return kept


def _services_keeping_nodes(folder: Path, fold_config: FoldConfig):
    base = default_services()
    defaults = default_skill_leaves()
    leaves = replace(defaults, fold=lambda name, key: defaults.fold(name, key, config=fold_config))

    def cell(options, perception):
        c = base.cell(options, perception)
        # Instrumentation only: the world's own methods, wrapped on this instance to record nodes.
        close, w = c.close, c.backend
        # Every overhead observation (one before each fold step, one at the end): the nodes it saw.
        before = keep_nodes_before(w, "capture", lambda camera="overhead": camera == "overhead")
        # Each release (the first arm of a two-arm release): how the fold laid the cloth down,
        # before the release and the retreat could move it.
        opened = keep_nodes_before(w, "open_gripper", lambda arm: w.is_holding(arm))
        moves = keep_nodes_before(w, "execute", lambda *args, **kwargs: True)

        def close_and_keep():
            g = w.garment
            np.savez(folder / "nodes.npz", nodes=w.cloth_nodes_m(), flat=w.flat_nodes_m(),
                     keypoint_names=np.array(list(g.keypoints)), keypoint_nodes=np.array(list(g.keypoints.values())),
                     kind=np.array(g.kind), observed=np.array(before),
                     moves=np.array(moves), released=np.array(opened) if opened else np.zeros((0,) + w.cloth_nodes_m().shape))
            close()
        c.close = close_and_keep
        return c
    return type(base)(perception=base.perception, leaves=lambda: leaves, cell=cell, emit=lambda s: None)


def run_seed(tree: str, init: str, seed: int, out: Path, weights: Path | None,
             fold_config: FoldConfig = FoldConfig(), plan_overrides: dict | None = None) -> str:
    folder = out / f"{tree}-{init}-{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    argv = ["--tree", tree, "--init", init, "--seed", str(seed), "--out", str(folder)]
    if weights is not None:
        argv += ["--keypoint-weights", str(weights)]
    t0 = time.perf_counter()
    options = parse_options(argv)
    if plan_overrides:
        cfg = options.config
        field_name = "towel_fold" if options.fabric == "towel" else "tshirt_fold"
        cfg = replace(cfg, **{field_name: replace(getattr(cfg, field_name), **plan_overrides)})
        options = replace(options, config=cfg)
    services = _services_keeping_nodes(folder, fold_config)
    rc = run_episode(options, services.perception(options), services)
    wall = time.perf_counter() - t0
    summary_path = folder / "summary.json"
    if not summary_path.exists():
        return f"{tree} {init} seed {seed}: exit {rc}, no summary ({wall:.0f} s)"
    s = json.loads(summary_path.read_text())
    v = s["fold_verdict"]
    head = (f"{tree} {init} seed {seed}: folded {'yes' if s['folded'] else 'no '}, "
            f"sequence {'completed' if s['fold_sequence_completed'] else 'NOT completed'}, "
            f"{s['actions']} actions, {wall:.0f} s")
    if v is None:
        return head + (f" | {s['failure_reason'][:160]}" if s["failure_reason"] else "")
    lines = [head + f" | judge {v['mean_distance_m'] * 100:.2f} cm, area {v['area_ratio']:.2f} x ideal"
             + (f" ({v['reason']})" if v["reason"] else "")]
    z = np.load(folder / "nodes.npz")
    kps = dict(zip(z["keypoint_names"].tolist(), z["keypoint_nodes"].tolist()))
    for layer in layer_residuals(z["nodes"], z["flat"], kps, str(z["kind"])):
        lines.append(f"    layer {layer.layer}: {layer.n_nodes:4d} nodes, mean {layer.mean_distance_m * 100:4.1f} cm, "
                     f"offset across {layer.across_first_m * 100:+5.1f} cm, along {layer.along_first_m * 100:+5.1f} cm")
    return "\n".join(lines)


def cli(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m benchmarks.fold_quality", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tree", default="fold_towel")
    p.add_argument("--init", default="flat")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--keypoint-weights", type=Path, default=None)
    p.add_argument("--out", type=Path, default=Path("runs") / "fold_quality")
    p.add_argument("--fold-set", nargs="*", default=[], metavar="NAME=VALUE",
                   help="override skills.config.FoldConfig fields (floats; tuples comma-separated)")
    p.add_argument("--plan-set", nargs="*", default=[], metavar="NAME=VALUE",
                   help="override the garment's fold-plan config (trees.config.TowelFoldConfig / TshirtFoldConfig), e.g. "
                        "sleeve_skill=pick_place")
    a = p.parse_args(argv)
    fold_config = replace(FoldConfig(), **_parse_overrides(a.fold_set, "FoldConfig"))
    plan = _parse_overrides(a.plan_set, "fold plan")
    if a.fold_set or a.plan_set:
        print(f"FoldConfig overrides {a.fold_set or 'none'}; fold-plan overrides {a.plan_set or 'none'}")
    rows = []
    for seed in a.seeds:
        rows.append(run_seed(a.tree, a.init, seed, a.out, a.keypoint_weights, fold_config, plan))
        print(rows[-1], flush=True)
    folded = sum(" folded yes" in r.splitlines()[0] for r in rows)
    print(f"\n{a.tree} from {a.init}: folded {folded}/{len(rows)} (seeds {' '.join(map(str, a.seeds))})")


if __name__ == "__main__":
    cli()
