"""The keypoint UNet on garment sizes it was not trained on: ``python -m benchmarks.keypoint_sizes``.

    python -m benchmarks.keypoint_sizes [--states flat,mild] [--seeds 10] [--first-seed 2000] [--out DIR]

The shipped weights saw ten towel sizes and four T-shirt shapes (``learning.make_keypoint_dataset``).
Per garment this renders one of those training sizes and three sizes outside them that still fit
the cell (``SIZES``: one smaller, one larger, one of an unseen proportion), each in the simulator's
seeded states (``sim.states``, the executive's world and overhead camera, arms parked), runs the
shipped UNet detector as the executive does, and scores it against ground truth: the garment's
keypoint nodes projected into the image, occluded where the rendered depth has another layer in
front (``perception.keypoints.dataset.labels_from_points``, the labels the weights were trained on).

Per size: the share of visible keypoints detected (overall and per keypoint), the median and 90th
percentile pixel error of the detected ones, the share of those within ``TOLERANCE_PX`` (the
held-out score's 4 px, ``learning.train_keypoints.score``) and the keypoints detected although
occluded. ``--out`` gets ``results.json`` (provenance, configuration, per-size scores, per-image
detail) and ``results.md`` (the table). Seeds must be development seeds (``executive.seeds``).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from kinematics.errors import FabricFoldError, PerceptionError
from perception.keypoints.base import KEYPOINT_NAMES, KeypointSet
from perception.keypoints.dataset import KeypointLabel
from sim.garments import GarmentSpec, TowelSpec, TShirtSpec

REPO_ROOT = Path(__file__).resolve().parents[1]
GARMENT_DIR = REPO_ROOT / "garments"
PROGRAM = "benchmarks.keypoint_sizes"
# The held-out score's tolerance (``within_4px`` in learning.train_keypoints.score; the weights
# README's goal), so a size's share here reads against the validation split's 94.7 %.
TOLERANCE_PX = 4.0
DEFAULT_STATES = ("flat", "mild")
# Shipped garment files have about the default towel's areal density (0.11 kg on 0.2 m^2); sizes
# made up here keep it, so a smaller towel is not a stiffer, heavier sheet in the states.
TOWEL_KG_PER_M2 = 0.11 / (0.5 * 0.4)


@dataclass(frozen=True)
class SizeCase:
    """One garment size to score: ``role`` is ``training`` (a size the weights were trained on, the
    baseline) or the way it leaves the training set; ``source`` where the size comes from."""

    role: str
    spec: GarmentSpec
    source: str
    why: str

    @property
    def kind(self) -> str:
        return self.spec.kind


def training_specs(kind: str) -> list[GarmentSpec]:
    """The sizes the shipped weights were trained on (the dataset generator's defaults)."""
    from learning.make_keypoint_dataset import towel_variants, tshirt_variants

    variants = towel_variants() if kind == "towel" else tshirt_variants()
    cls = TowelSpec if kind == "towel" else TShirtSpec
    return [cls(**{k: v for k, v in variant.items() if k != "kind"}) for variant in variants]


def _garment_file(name: str) -> GarmentSpec:
    from sim.garment_file import read_garment_file

    return read_garment_file(GARMENT_DIR / name)


def _towel(width_m: float, height_m: float) -> TowelSpec:
    return TowelSpec(width_m=width_m, height_m=height_m, mass_kg=round(TOWEL_KG_PER_M2 * width_m * height_m, 4))


def size_cases() -> list[SizeCase]:
    """Per garment, the baseline training size and three sizes outside the training set. The shipped
    garment files are used where one leaves the training set the intended way, so the record speaks
    for a garment a user runs."""
    towels, shirts = training_specs("towel"), training_specs("tshirt")
    return [
        SizeCase("training", towels[8], "learning.make_keypoint_dataset towel_variants()[8]",
                 "the training size nearest the default 0.50 x 0.40 m towel"),
        SizeCase("smaller", _towel(0.25, 0.20), "made up here",
                 "both sides below the smallest trained (0.30 and 0.25 m); proportion 1.25, inside the trained 1.0-1.74"),
        SizeCase("larger", _garment_file("towel-large.toml"), "garments/towel-large.toml",
                 "both sides above the largest trained (0.55 and 0.45 m), 1.7 x the largest trained area; "
                 "proportion 1.27, inside the trained range"),
        SizeCase("proportion", _towel(0.55, 0.25), "made up here",
                 "each side inside the trained range (the longest and the shortest trained), proportion 2.2 "
                 "against at most 1.74 trained"),
        SizeCase("training", shirts[0], "learning.make_keypoint_dataset tshirt_variants()[0]",
                 "the first training shape, which is the default T-shirt"),
        SizeCase("smaller", _garment_file("tshirt-child-small.toml"), "garments/tshirt-child-small.toml",
                 "every length below the trained range (body 0.32 x 0.40 m against 0.34-0.42 x 0.44-0.52, "
                 "sleeves 0.30 against 0.32-0.38, a smaller neck); body proportion 0.80, inside the trained 0.69-0.84"),
        SizeCase("larger", _garment_file("tshirt-adult-small.toml"), "garments/tshirt-adult-small.toml",
                 "every length above the trained range (body 0.46 x 0.66 m, sleeves 0.60 x 0.12 m), "
                 "sleeves at 72 deg against 45-62; body proportion 0.70, inside the trained range"),
        SizeCase("proportion", replace(shirts[2], body_length_m=0.44), "tshirt_variants()[2], body 0.50 -> 0.44 m",
                 "the widest trained body (0.42 m) at the shortest trained length (0.44 m): every dimension "
                 "trained, the body's proportion 0.95 against at most 0.84"),
    ]


def _proportion(spec: GarmentSpec) -> float:
    # A towel is rendered at every rotation, so only its long side over its short side is a shape;
    # a T-shirt's is its body's width over its length.
    if isinstance(spec, TowelSpec):
        return max(spec.width_m, spec.height_m) / min(spec.width_m, spec.height_m)
    return spec.body_width_m / spec.body_length_m


def _measures(spec: GarmentSpec) -> dict[str, float]:
    from sim.garment_file import size_fields

    if isinstance(spec, TowelSpec):
        out = {"long_side_m": max(spec.width_m, spec.height_m), "short_side_m": min(spec.width_m, spec.height_m)}
    else:
        out = {name: float(getattr(spec, name)) for name in size_fields(spec)}
        out["sleeve_angle_deg"] = float(spec.sleeve_angle_deg)
    out["proportion"] = _proportion(spec)
    return out


def outside_training(spec: GarmentSpec, training: list[GarmentSpec] | None = None) -> list[str]:
    """The measures of ``spec`` (lengths, sleeve angle, proportion) outside the range the training
    sizes span, as ``"name value outside [lo, hi]"``; empty for a size inside every range."""
    training = training_specs(spec.kind) if training is None else training
    spans = [_measures(t) for t in training]
    out = []
    for name, value in _measures(spec).items():
        lo, hi = min(s[name] for s in spans), max(s[name] for s in spans)
        if value < lo - 1e-9 or value > hi + 1e-9:
            out.append(f"{name} {value:.3g} outside [{lo:.3g}, {hi:.3g}]")
    return out


def workspace(spec: GarmentSpec):
    """The cell the executive refuses garments by (``executive.cell.garment_from_file``)."""
    from sim.garment_file import Workspace
    from sim.world import WorldConfig
    from trees.validity import ActionValidityConfig

    v = ActionValidityConfig()
    return Workspace.of_world(WorldConfig(garment=spec), (v.reach_inner_m, v.reach_outer_m))


def size_text(spec: GarmentSpec) -> str:
    if isinstance(spec, TowelSpec):
        return f"{spec.width_m:.3g} x {spec.height_m:.3g} m"
    return (f"body {spec.body_width_m:.3g} x {spec.body_length_m:.3g} m, sleeves {spec.sleeve_length_m:.3g} m "
            f"at {spec.sleeve_angle_deg:g} deg")


# ---- scoring (pure) ----------------------------------------------------------------------------

@dataclass(frozen=True)
class ImageScore:
    """One image's keypoints in the contract's order: ground truth (COCO visibility: 0 outside the
    image, 1 occluded, 2 visible) beside what the detector answered."""

    names: tuple[str, ...]
    truth_uv_px: np.ndarray  # (K, 2)
    visibility: np.ndarray  # (K,) int
    detected: np.ndarray  # (K,) bool
    uv_px: np.ndarray  # (K, 2), NaN where not detected
    # The detector's crop pixels per image pixel: a larger garment is seen through a coarser crop,
    # so its image-pixel error grows even where the net places keypoints as well as on a trained size.
    crop_scale: float = float("nan")

    @property
    def errors_px(self) -> np.ndarray:
        """(K,) pixel error where the keypoint is visible and detected, NaN elsewhere."""
        e = np.linalg.norm(self.uv_px - self.truth_uv_px, axis=1)
        return np.where((self.visibility == 2) & self.detected, e, np.nan)


def match(kps: KeypointSet | None, labels: tuple[KeypointLabel, ...], fabric: str,
          crop_scale: float = float("nan")) -> ImageScore:
    """Pair the detector's answer with the labels by keypoint name (towel corners are named by
    image position on both sides); ``kps`` None: nothing detected (e.g. no fabric mask)."""
    names = KEYPOINT_NAMES[fabric]
    by_name = {lab.name: lab for lab in labels}
    if set(by_name) != set(names):
        raise ValueError(f"{fabric} labels must name {names}, got {sorted(by_name)}")
    truth = np.array([by_name[n].uv_px for n in names], dtype=float)
    vis = np.array([by_name[n].visibility for n in names], dtype=int)
    uv = np.full((len(names), 2), np.nan)
    det = np.zeros(len(names), dtype=bool)
    for i, n in enumerate(names):
        found = kps.uv(n) if kps is not None else None
        if found is not None:
            uv[i], det[i] = found, True
    return ImageScore(tuple(names), truth, vis, det, uv, float(crop_scale))


def score(images: list[ImageScore], tolerance_px: float = TOLERANCE_PX) -> dict:
    """Detection rate (visible keypoints detected), overall and per keypoint; median, 90th
    percentile and mean pixel error of the visible keypoints detected, and the share of them
    within ``tolerance_px``; occluded or out-of-image keypoints the detector called detected."""
    names = images[0].names if images else ()
    per = {n: {"visible": 0, "detected": 0, "errors": []} for n in names}
    crop_e = []
    n_hidden = n_false = 0
    for im in images:
        if im.names != names:
            raise ValueError("every image of one score must have the same keypoints")
        errs = im.errors_px
        for i, n in enumerate(names):
            if im.visibility[i] == 2:
                per[n]["visible"] += 1
                if im.detected[i]:
                    per[n]["detected"] += 1
                    per[n]["errors"].append(float(errs[i]))
                    crop_e.append(float(errs[i]) * im.crop_scale)
            else:
                n_hidden += 1
                n_false += int(im.detected[i])
    all_e = np.array([e for p in per.values() for e in p["errors"]], dtype=float)
    n_vis = sum(p["visible"] for p in per.values())
    n_det = sum(p["detected"] for p in per.values())

    def stat(fn):
        return float(fn(all_e)) if len(all_e) else None

    return {
        "n_images": len(images),
        "n_visible": n_vis,
        "n_detected": n_det,
        "detection_rate": n_det / n_vis if n_vis else None,
        "median_px": stat(np.median),
        "p90_px": stat(lambda e: np.percentile(e, 90)),
        "mean_px": stat(np.mean),
        "max_px": stat(np.max),
        "median_crop_px": float(np.nanmedian(crop_e)) if np.isfinite(crop_e).any() else None,
        "within_tolerance": stat(lambda e: np.mean(e <= tolerance_px)),
        "tolerance_px": tolerance_px,
        "n_hidden": n_hidden,
        "n_hidden_detected": n_false,
        "per_keypoint": {n: {"visible": p["visible"], "detected": p["detected"],
                             "detection_rate": p["detected"] / p["visible"] if p["visible"] else None,
                             "median_px": float(np.median(p["errors"])) if p["errors"] else None}
                         for n, p in per.items()},
    }


# ---- rendering and detection (pybullet) ---------------------------------------------------------

def render_and_detect(case: SizeCase, states: tuple[str, ...], seeds: list[int], detector, masker) -> tuple[list, list]:
    """For each (seed, state): the seeded state of ``case``'s garment, one overhead capture, the
    detector's answer and the labels. Returns (per-image records, states that failed)."""
    from benchmarks.perception import _park_arms, _state
    from learning.make_keypoint_dataset import _contract_names
    from perception.keypoints.crop import crop_for_mask
    from perception.keypoints.dataset import labels_from_points
    from sim import PybulletWorld, WorldConfig

    records, failed = [], []
    with PybulletWorld(WorldConfig(garment=case.spec)) as world:
        _park_arms(world)
        names = _contract_names(world.garment)
        for seed in seeds:
            for state in states:
                try:
                    coverage = _state(world, state, seed)
                except FabricFoldError as e:
                    failed.append({"seed": seed, "state": state, "error": f"{type(e).__name__}: {e}"})
                    continue
                frame = world.capture("overhead")
                nodes = world.cloth_nodes_m()
                points = {names[k]: nodes[i] for k, i in world.garment.keypoints.items()}
                labels = labels_from_points(frame.camera, frame.depth_m, points, case.kind)
                mask = masker.mask(frame, allow_empty=True)
                try:
                    kps = detector.detect(frame, mask, case.kind)
                    scale = crop_for_mask(mask, detector.config.input_px, detector.config.margin_frac).scale
                except PerceptionError:  # too little cloth in the mask: nothing detected
                    kps, scale = None, float("nan")
                im = match(kps, labels, case.kind, scale)
                records.append({"seed": seed, "state": state, "mesh_coverage": round(float(coverage), 4),
                                "mask_px": int(mask.sum()), "image": im})
    return records, failed


def _image_json(rec: dict) -> dict:
    im: ImageScore = rec["image"]
    errs = im.errors_px
    kps = {}
    for i, n in enumerate(im.names):
        kps[n] = {"truth_uv_px": [round(float(x), 2) for x in im.truth_uv_px[i]], "visibility": int(im.visibility[i]),
                  "detected": bool(im.detected[i]),
                  "uv_px": [round(float(x), 2) for x in im.uv_px[i]] if im.detected[i] else None,
                  "error_px": None if math.isnan(errs[i]) else round(float(errs[i]), 2)}
    scale = None if math.isnan(im.crop_scale) else round(im.crop_scale, 4)
    return {k: v for k, v in rec.items() if k != "image"} | {"crop_px_per_image_px": scale, "keypoints": kps}


def _fmt(x, spec: str = ".2f", pct: bool = False) -> str:
    if x is None:
        return "n/a"
    return f"{100 * x:.0f} %" if pct else format(x, spec)


def table_md(sizes: list[dict]) -> str:
    """The record's Markdown table: one row per size, per-keypoint detection rates after the overall one."""
    lines = []
    for kind in ("towel", "tshirt"):
        rows = [s for s in sizes if s["garment"] == kind]
        if not rows:
            continue
        names = KEYPOINT_NAMES[kind]
        lines += [f"| {kind} size | role | images | detected | " + " | ".join(names)
                  + f" | median px | p90 px | within {TOLERANCE_PX:g} px | median crop px | occluded called detected |",
                  "|---|---|---|---|" + "---|" * len(names) + "---|---|---|---|---|"]
        for s in rows:
            sc = s["score"]
            per = [_fmt(sc["per_keypoint"].get(n, {}).get("detection_rate"), pct=True) for n in names]
            hidden = f"{sc['n_hidden_detected']}/{sc['n_hidden']}" if sc["n_hidden"] else "0/0"
            lines.append(f"| {s['size']} | {s['role']} | {sc['n_images']} | {_fmt(sc['detection_rate'], pct=True)} | "
                         + " | ".join(per) + f" | {_fmt(sc['median_px'])} | {_fmt(sc['p90_px'])} | "
                         f"{_fmt(sc['within_tolerance'], pct=True)} | {_fmt(sc['median_crop_px'])} | {hidden} |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog=f"python -m {PROGRAM}", description=__doc__.split("\n")[0])
    ap.add_argument("--states", default=",".join(DEFAULT_STATES), help="comma-separated initial states")
    ap.add_argument("--seeds", type=int, default=10, help="seeds per state")
    ap.add_argument("--first-seed", type=int, default=2000, help="the first development seed")
    ap.add_argument("--garments", default="towel,tshirt", help="comma-separated garment kinds")
    ap.add_argument("--out", type=Path, default=None, help="write results.json and results.md here")
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    args = ap.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv

    import torch

    from executive.provenance import describe, portable_path
    from executive.seeds import development_seeds
    from perception.keypoints.unet import DEFAULT_WEIGHTS, UNetKeypointDetector
    from perception.mask import FabricMasker
    from sim.garment_file import garment_record
    from sim.states import states_for

    try:
        seeds = development_seeds(args.seeds, args.first_seed)
    except ValueError as e:
        ap.error(str(e))
    states = tuple(s.strip() for s in args.states.split(",") if s.strip())
    kinds = tuple(k.strip() for k in args.garments.split(",") if k.strip())
    cases = [c for c in size_cases() if c.kind in kinds]
    if not states or not cases:
        ap.error("give at least one state and one garment kind")
    for c in cases:
        bad = [s for s in states if s not in states_for(c.kind)]
        if bad:
            ap.error(f"{c.kind} has no initial state {', '.join(bad)}")
    torch.set_num_threads(args.threads)
    detector = UNetKeypointDetector(DEFAULT_WEIGHTS)
    masker = FabricMasker()
    print(f"{len(cases)} sizes x {len(states)} states x {len(seeds)} seeds ({seeds[0]}-{seeds[-1]}); "
          f"torch threads {args.threads}; load average {os.getloadavg()[0]:.1f}", flush=True)
    t0 = time.perf_counter()
    sizes = []
    for i, case in enumerate(cases, 1):
        t = time.perf_counter()
        records, failed = render_and_detect(case, states, seeds, detector, masker)
        sc = score([r["image"] for r in records])
        sizes.append({"garment": case.kind, "role": case.role, "size": size_text(case.spec), "source": case.source,
                      "why": case.why, "outside_training": outside_training(case.spec),
                      "spec": garment_record(case.spec), "failed_states": failed, "score": sc,
                      "images": [_image_json(r) for r in records]})
        print(f"[{i}/{len(cases)}] {case.kind} {case.role} ({size_text(case.spec)}): {sc['n_images']} images"
              f"{f' ({len(failed)} states failed)' if failed else ''}, detected {_fmt(sc['detection_rate'], pct=True)}, "
              f"median {_fmt(sc['median_px'])} px, p90 {_fmt(sc['p90_px'])} px, within {TOLERANCE_PX:g} px "
              f"{_fmt(sc['within_tolerance'], pct=True)}; {time.perf_counter() - t:.0f} s", flush=True)
    wall_s = time.perf_counter() - t0
    config = {"states": list(states), "seeds": seeds, "garments": list(kinds), "tolerance_px": TOLERANCE_PX,
              "threads": args.threads,
              "detector": {"weights": portable_path(DEFAULT_WEIGHTS), "bf16": detector.bf16,
                           "min_confidence": detector.min_confidence, "min_peak_mass": detector.min_peak_mass,
                           "mirror_average": detector.mirror_average},
              "sizes": [{"garment": c.kind, "role": c.role, "source": c.source, "spec": garment_record(c.spec)}
                        for c in cases]}
    prov = describe(config, argv, PROGRAM, seeds, {"keypoint_unet": DEFAULT_WEIGHTS})
    print(f"{time.perf_counter() - t0:.0f} s; weights sha256 {prov['weights']['keypoint_unet']['sha256'][:16]}...")
    print(table_md(sizes))
    if args.out is None:
        return 0
    meta = {"command": prov["command"], "commit": prov["commit"], "dirty": prov["dirty"], "seeds": seeds,
            "seed_split": prov["seed_split"], "states": list(states), "tolerance_px": TOLERANCE_PX,
            "weights": prov["weights"], "wall_s": round(wall_s, 1), "provenance": dict(prov)}
    # The results table (benchmarks.results_table) shows ``rows``: each size's share within tolerance.
    rows = {f"{s['garment']} {s['role']}, within {TOLERANCE_PX:g} px": {"now": s["score"]["within_tolerance"]}
            for s in sizes if s["score"]["within_tolerance"] is not None}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps({"meta": meta, "rows": rows, "sizes": sizes}, indent=1) + "\n")
    md = [f"# Keypoint UNet on garment sizes outside its training set ({len(seeds)} development seeds, "
          f"{', '.join(states)})", "", table_md(sizes),
          f"Command: `{meta['command']}` at commit `{meta['commit']}`" + (" (uncommitted changes)" if meta["dirty"] else "")
          + f"; weights sha256 `{meta['weights']['keypoint_unet']['sha256']}`; {wall_s:.0f} s wall.", ""]
    (args.out / "results.md").write_text("\n".join(md))
    print(f"wrote {args.out / 'results.json'} and {args.out / 'results.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
