"""Static calibration of the resolution-aware cloth material (``sim.material``, ``sim.statics``).

    python -m benchmarks.material                      # towel cloth: cantilever, hang, corner hang
    python -m benchmarks.material --exponents 0 -2 -4 -6 --overhangs 0.08 0.15

The default mesh (240 Hz) against the half-edge mesh (480 Hz, as ``benchmarks.sim --resolution``
runs it). Cantilever: the fine mesh's bending constant is swept over the given bending exponents
(k_b = 0.01 x 0.5 ** e); for each overhang the exponent at which the fine tip drop equals the
default mesh's is interpolated linearly between the two sweep points around it. Hang and corner hang compare
stretch and sag with the derived scaling and with none (the same per-spring constants).
No episode is run here: this is what the material is calibrated on.
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from sim.cloth import ClothParams
from sim.errors import ClothUnstable
from sim.garments import TowelSpec
from sim.material import MaterialScaling, reference_edge_m, spring_constants
from sim.statics import StaticsConfig, cantilever, corner_hang, hang


def _towel_piece(width_m: float, height_m: float, fine_scale: float):
    """A piece of the default towel's cloth (same areal density, same reference edge): at the
    default edge and at ``fine_scale`` times it. Pieces, not the whole towel, keep the half-edge
    runs affordable on 2 shared cores."""
    base = TowelSpec()
    density = base.mass_kg / (base.width_m * base.height_m)
    piece = dataclasses.replace(base, width_m=width_m, height_m=height_m, mass_kg=density * width_m * height_m)
    return piece, dataclasses.replace(piece, edge_m=piece.edge_m * fine_scale)


def matching_exponent(exponents, drops_m, target_m: float) -> float:
    """Interpolate the exponent whose fine-mesh drop equals ``target_m`` (drops fall as the
    bending constant rises, i.e. as the exponent goes more negative); NaN outside the sweep."""
    e = np.asarray(exponents, dtype=float)
    d = np.asarray(drops_m, dtype=float)
    order = np.argsort(e)
    e, d = e[order], d[order]
    for i in range(len(e) - 1):
        lo, hi = sorted((d[i], d[i + 1]))
        if lo <= target_m <= hi and d[i] != d[i + 1]:
            return float(e[i] + (target_m - d[i]) * (e[i + 1] - e[i]) / (d[i + 1] - d[i]))
    return float("nan")


def run_cantilever(overhangs, exponents, settle_s: float, bending: float | None = None) -> list[float]:
    """``bending``: the default mesh's bending constant for this sweep (default: the material's).
    A stiffer one tests the exponent where the overhang is stiff enough to tell."""
    kind = "towel"
    params = ClothParams() if bending is None else ClothParams(bending_stiffness=bending)
    coarse, fine = _towel_piece(0.30, 0.10, 0.5)
    cc, cf = StaticsConfig(240.0, settle_s), StaticsConfig(480.0, settle_s)
    print(f"cantilever (a {coarse.width_m:.2f} x {coarse.height_m:.2f} m strip of towel cloth pushed over a table edge "
          f"along its length, {settle_s:.1f} s of physics): tip drop below the table top", flush=True)
    found = []
    for ovh in overhangs:
        t = time.perf_counter()
        ref = cantilever(coarse, params, ovh, config=cc)
        print(f"  overhang {ovh:.3f} m  default mesh ({ref.nodes} nodes, bending {params.bending_stiffness:g}): "
              f"drop {ref.tip_drop_m * 100:6.2f} cm (last 0.5 s {ref.drop_change_m * 1000:+.1f} mm)  (table part slid {ref.slid_m * 1000:+.1f} mm, "
              f"{time.perf_counter() - t:.0f} s)", flush=True)
        drops = []
        for e in exponents:
            t = time.perf_counter()
            scaling = MaterialScaling(bending_exponent=e)
            k_b = spring_constants(params.elastic_stiffness, params.damping_stiffness, params.bending_stiffness,
                                   fine.edge_m, reference_edge_m(kind), scaling).bending_n_per_m
            try:
                r = cantilever(fine, params, ovh, scaling=scaling, config=cf)
            except ClothUnstable as err:
                drops.append(float("nan"))
                print(f"      half edge bending exponent {e:+5.2f} (k_b {k_b:.4g}): {err}", flush=True)
                continue
            drops.append(r.tip_drop_m)
            print(f"      half edge ({r.nodes} nodes) bending exponent {e:+5.2f} (k_b {k_b:.4g}): drop "
                  f"{r.tip_drop_m * 100:6.2f} cm (last 0.5 s {r.drop_change_m * 1000:+.1f} mm)  (slid {r.slid_m * 1000:+.1f} mm, {time.perf_counter() - t:.0f} s)",
                  flush=True)
        m = matching_exponent(exponents, drops, ref.tip_drop_m)
        found.append(m)
        print(f"    -> exponent matching the default mesh's drop: {m:+.2f}", flush=True)
    return found


def run_hangs(settle_s: float) -> None:
    params = ClothParams()
    strip, strip_fine = _towel_piece(0.10, 0.40, 0.5)
    sheet, sheet_fine = _towel_piece(0.30, 0.20, 0.5)
    cc, cf = StaticsConfig(240.0, settle_s), StaticsConfig(480.0, settle_s)
    rows = [("default mesh", strip, sheet, MaterialScaling(), cc),
            ("half edge, scaled", strip_fine, sheet_fine, MaterialScaling(), cf),
            ("half edge, unscaled", strip_fine, sheet_fine, MaterialScaling.none(), cf)]
    print(f"hanging towel cloth ({settle_s:.1f} s of physics): a {strip.width_m:.2f} x {strip.height_m:.2f} m strip from "
          f"its whole top edge; a {sheet.width_m:.2f} x {sheet.height_m:.2f} m sheet from 2 cm patches at its top corners",
          flush=True)
    for label, s1, s2, scaling, cfg in rows:
        t = time.perf_counter()
        h = hang(s1, params, scaling, cfg)
        c = corner_hang(s2, params, scaling, cfg)
        print(f"  {label:20s} strip: strain {h.strain * 100:5.2f} % ({h.nodes} nodes)   sheet: top-edge middle sags "
              f"{c.mid_sag_m * 100:5.2f} cm, lowest node {c.bottom_depth_m * 100:5.2f} cm below the corners "
              f"({c.nodes} nodes)  ({time.perf_counter() - t:.0f} s)", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.material", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--overhangs", type=float, nargs="+", default=[0.06, 0.10])
    ap.add_argument("--exponents", type=float, nargs="+", default=[0.0, -2.0, -4.0, -6.0])
    ap.add_argument("--settle-s", type=float, default=2.5)
    ap.add_argument("--bending", type=float, default=None,
                    help="cantilever: the default mesh's bending constant (default: ClothParams')")
    ap.add_argument("--skip-hangs", action="store_true")
    ap.add_argument("--skip-cantilever", action="store_true")
    a = ap.parse_args(argv)
    if not a.skip_cantilever:
        found = run_cantilever(a.overhangs, a.exponents, a.settle_s, a.bending)
        ok = [f for f in found if np.isfinite(f)]
        print(f"matching bending exponents: {', '.join(f'{f:+.2f}' for f in found)}; mean "
              f"{np.mean(ok) if ok else float('nan'):+.2f} (derived: {MaterialScaling().bending_exponent:+.2f})")
    if not a.skip_hangs:
        run_hangs(a.settle_s)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
