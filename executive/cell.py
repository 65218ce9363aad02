"""Builds the dry-run cell: the pybullet world in its seeded initial state, the kinematics the
skills need, and the per-garment calibration (Eq. 1's flat pixel count, Eq. 4's d0).

Calibration follows what a real cell does once per garment: capture it lying flat, take the mask's
pixel count as the flat reference and the detected same-side keypoint distances as d0. When the
detector misses a keypoint on the flat garment, d0 falls back to the garment model's flat
keypoints (simulator geometry) and the summary says so.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from kinematics.errors import ConfigError, FabricFoldError
from trees.config import TreeConfig, tshirt_same_side_pairs
from trees.deps import PerceptionKit
from trees.policy import same_side_measures


@dataclass(frozen=True)
class CellRequest:
    fabric: str
    init: str
    seed: int
    gui: bool = False
    # Where the arms wait between actions (skills return to where they started): "retract" keeps
    # both arms outside the overhead camera's view of the cloth, "home" (the kinematics default)
    # leaves the grippers over the workspace centre, hiding the middle of the cloth.
    park: str = "retract"
    # Start from the cloth nodes saved in this .npz (a run folder's cloth_NN.npz) instead of the
    # seeded ``init`` state: replays one moment of an episode.
    init_file: object = None
    # skills.monitor.MonitorConfig.mode for every executed control step: "enforce" stops both arms
    # and fails the skill on a joint-limit or clearance violation, "record" only counts, "off"
    # checks nothing.
    monitor: str = "enforce"
    # The garment's spec (sim.garments.TowelSpec / TShirtSpec, e.g. from garment_from_file);
    # None: the fabric's default garment.
    garment: object = None


@dataclass(frozen=True)
class Calibration:
    flat_px: float
    d0_m: dict = field(default_factory=dict)  # side -> metres
    d0_source: str = "none"  # "flat capture", "garment model" or "none" (towel)
    template_source: str = "none"  # where the flat template's keypoints came from


@dataclass
class Cell:
    backend: object
    setup_kwargs: dict
    calibration: Calibration
    initial_state: dict
    ground_truth_coverage: Callable[[], float] | None = None
    judge_fold: Callable[[], object] | None = None  # -> executive.fold_judge.FoldVerdict (simulator truth)
    # Writes the cloth's final node positions (simulator truth, for benchmarks.census) to a path;
    # a real cell has none.
    save_ground_truth: Callable[[object], None] | None = None
    close: Callable[[], None] = lambda: None
    # The garment the cell holds, as a garment file gives it (sim.garment_file.garment_record);
    # None where the cell does not know it.
    garment: dict | None = None

    def tree_config(self, config: TreeConfig, fabric: str) -> TreeConfig:
        """``config`` with d0 replaced by this cell's calibration (T-shirt only)."""
        if fabric != "tshirt" or not self.calibration.d0_m:
            return config
        d0 = self.calibration.d0_m
        pairs = dict(config.unfold.same_side_pairs)
        pairs["tshirt"] = tshirt_same_side_pairs(d0["left"], d0["right"])
        return replace(config, unfold=replace(config.unfold, same_side_pairs=pairs))


def _flat_d0(frame, mask, perception: PerceptionKit, world, tolerance: float = 0.25) -> tuple[dict, str]:
    """d0 per side from the detector on the flat capture, unless it misses a keypoint or disagrees
    with the garment model by more than ``tolerance`` (e.g. an arm hides a shoulder)."""
    model = world.garment.keypoints
    flat = world.flat_nodes_m()
    modelled = {s: float(np.linalg.norm(flat[model[f"{s}_shoulder"], :2] - flat[model[f"{s}_sleeve"], :2]))
                for s in ("left", "right")}
    kps = perception.detector.detect(frame, mask, "tshirt")
    measured = {m.side: m.distance_m for m in same_side_measures(kps, frame.camera, tshirt_same_side_pairs(1.0))}
    if set(measured) != {"left", "right"}:
        return modelled, f"garment model (flat capture missed {sorted({'left', 'right'} - set(measured))})"
    off = {s: abs(measured[s] / modelled[s] - 1) for s in measured}
    if max(off.values()) > tolerance:
        detail = ", ".join(f"{s} {measured[s]:.3f} m vs {modelled[s]:.3f} m" for s in ("left", "right"))
        return modelled, f"garment model (flat capture disagreed: {detail})"
    return measured, "flat capture"


def _flat_template(frame, mask, perception: PerceptionKit, world, fabric: str):
    """The flat capture's detected keypoints on the table; a keypoint the detector misses there
    comes from the garment model (simulator geometry), and the source says so."""
    from perception.registration import FlatTemplate, keypoints_on_table, mask_points_m

    model = world.garment.keypoints
    flat = world.flat_nodes_m()
    kps = perception.detector.detect(frame, mask, fabric)
    names = tuple(model)
    seen = keypoints_on_table(kps, frame.camera, names)
    points = {n: tuple(map(float, seen[n])) if n in seen else tuple(map(float, flat[model[n], :2])) for n in names}
    missed = sorted(set(names) - set(seen))
    return FlatTemplate(fabric, points, "flat capture" if not missed else f"flat capture, model for {missed}",
                        outline_m=mask_points_m(mask, frame.camera))


def garment_from_file(path) -> object:
    """The garment a ``--garment`` file describes, if it fits this cell: laid flat, inside the
    overhead camera's view and every part of it within one arm's top-down reach. Raises
    ``ConfigError`` with one line otherwise (``sim.garment_file``)."""
    from sim.garment_file import Workspace, check_fits, read_garment_file
    from sim.world import WorldConfig
    from trees.validity import ActionValidityConfig

    spec = read_garment_file(path)
    # The reach ring itself, not the policy's narrower one (ActionValidityConfig.reach_margin_m keeps
    # grasps off its edges): the default T-shirt's cuffs lie 0.205 m from the bases, inside that margin.
    v = ActionValidityConfig()
    try:
        check_fits(spec, Workspace.of_world(WorldConfig(garment=spec), (v.reach_inner_m, v.reach_outer_m)))
    except ConfigError as e:
        raise type(e)(f"{path}: {e}") from None
    return spec


def build_sim_cell(request: CellRequest, perception: PerceptionKit) -> Cell:
    """The pybullet cell (imports the simulator and kinematics only when called)."""
    from kinematics.dls import DlsIK
    from kinematics.dual_arm import HOME_Q_RAD, RETRACT_Q_RAD, DualArmConfig
    from kinematics.trajectory import TrajectoryPlanner
    from perception.coverage import CoverageEstimator
    from sim.garment_file import garment_record
    from sim.garments import default_spec
    from sim.world import PybulletWorld, WorldConfig
    from sim.states import InitialStates
    from skills.monitor import MonitorConfig, MonitoredBackend

    try:
        from kinematics.clearance import ClearanceChecker
    except ImportError as e:
        raise FabricFoldError(f"the dry-run needs kinematics.clearance.ClearanceChecker, which is not "
                              f"available yet ({e})") from e

    garment = default_spec(request.fabric) if request.garment is None else request.garment
    if garment.kind != request.fabric:
        raise ConfigError(f"the garment is a {garment.kind}, the cell was asked for a {request.fabric}")
    parks = {"retract": RETRACT_Q_RAD, "home": HOME_Q_RAD}
    if request.park not in parks:
        raise ConfigError(f"unknown park pose {request.park!r}; known: {', '.join(parks)}")
    arms = DualArmConfig(home_q_rad=parks[request.park])
    # The flat calibration runs in a world of its own: a cached state restored into a world that has
    # already stepped its cloth does not stay put (crumpled T-shirt, seed 1000: the pile crept 10 cm
    # in 3 s after a 1 s flat settle, 1.7 cm without one; the fling's first grasp closed on bare table).
    calib = PybulletWorld(WorldConfig(garment=garment, arms=arms))
    try:
        calib.settle(1.0)
        flat = calib.capture("overhead")
        flat_mask = perception.masker.mask(flat)
        coverage = CoverageEstimator.from_flat_mask(flat_mask)
        d0, source = _flat_d0(flat, flat_mask, perception, calib) if request.fabric == "tshirt" else ({}, "none")
        template = _flat_template(flat, flat_mask, perception, calib, request.fabric)
    finally:
        calib.close()
    world = PybulletWorld(WorldConfig(garment=garment, gui=request.gui, arms=arms))
    try:
        if request.init_file is not None:
            state = _state_from_file(world, request.init_file)
        else:
            state = InitialStates().apply(world, request.init, request.seed)
        dual_arm = world.dual_arm
        ik = DlsIK(dual_arm)
        # its own clearance checker: the planner's is not to be shared across callers
        backend = MonitoredBackend(world, dual_arm, clearance=ClearanceChecker(dual_arm),
                                   config=MonitorConfig(mode=request.monitor))
        kwargs = {"backend": backend, "ik": ik, "planner": TrajectoryPlanner(dual_arm, ik=ik), "dual_arm": dual_arm,
                  "clearance": ClearanceChecker(dual_arm), "coverage": coverage, "flat_template": template}
    except BaseException:
        world.close()
        raise
    return Cell(backend=backend, setup_kwargs=kwargs,
                calibration=Calibration(coverage.flat_px, d0, source, template.source),
                initial_state={"name": state.name, "seed": state.seed, "mesh_coverage": state.coverage,
                               "from_cache": state.from_cache},
                ground_truth_coverage=world.mesh_coverage, judge_fold=lambda: _judge(world),
                save_ground_truth=lambda path: _save_nodes(world, path), close=world.close,
                garment=garment_record(garment))


def _state_from_file(world, path):
    from sim.states import GeneratedState

    try:
        nodes = np.load(path)["nodes_m"]
    except (OSError, KeyError, ValueError) as e:
        raise ConfigError(f"--init-file {str(path)!r} is not a saved cloth state ({type(e).__name__})") from None
    if nodes.shape != world.cloth_nodes_m().shape:
        raise ConfigError(f"--init-file {str(path)!r} holds {nodes.shape[0]} nodes; this garment has "
                          f"{world.cloth_nodes_m().shape[0]}")
    world.set_cloth_state(nodes)
    world.settle(0.5)
    return GeneratedState(f"file:{path.name}", 0, world.cloth_nodes_m(), world.mesh_coverage(), True)


def _save_nodes(world, path) -> None:
    np.savez_compressed(path, nodes_m=world.cloth_nodes_m(), flat_nodes_m=world.flat_nodes_m())


def _judge(world):
    from executive.fold_judge import judge_fold
    from sim.coverage import covered_area_m2

    g = world.garment
    return judge_fold(world.cloth_nodes_m(), world.flat_nodes_m(), g.triangles, g.keypoints, g.kind, covered_area_m2)
