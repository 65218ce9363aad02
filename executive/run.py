"""``python -m executive.run --tree NAME``: run a FabricFold tree in the pybullet dry-run.

Prints one line per action and a summary; writes the tree dumps, ``trace.jsonl``, an overhead image
per action, ``coverage.png`` and ``summary.json`` into ``--out``. Exit codes: 0 the tree succeeded,
1 it failed (the summary says why: also a backend error no skill caught, or a backend that stopped
making progress), 2 bad usage (unknown tree, bad option value, missing weights, a ``--garment`` file
that is malformed or does not fit the cell, an ``--out`` that is a file or a folder that cannot be
created or written, a ``--rerun`` path that is not a writable ``.rrd`` file or rerun-sdk not installed),
130 interrupted with Ctrl-C, 143 stopped with SIGTERM.

SIGTERM halts like Ctrl-C: the running skill cancels its motion, both grippers open, the arms
stop, the trace is flushed and the summary written (status INTERRUPTED); then the exit code is
143. Further SIGTERMs are ignored while that happens, so that the summary gets written.
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

from executive.exit_codes import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_USAGE
from kinematics.errors import ConfigError, FabricFoldError, MissingWeights
from trees.config import FABRICS, POLICY_MODES, TOWEL_FOLD_CARRIES, PrimitivePolicyConfig, TreeConfig
from trees.gate import PAPER_GATE
from trees.registry import UnknownTree, default_fabric, known_trees

INITS = ("crumpled", "mild", "tucked_sleeve", "flat", "half", "sleeve_over")


class UsageError(ConfigError):
    """A command-line option is missing or out of range."""


class Terminated(KeyboardInterrupt):
    """Raised by the SIGTERM handler: a KeyboardInterrupt, so every Ctrl-C path (halt, trace,
    summary) runs for it too."""


def check_out_dir(out: Path) -> None:
    """``out`` must be a folder that exists or can be created, and that takes a file; creates it.
    Raises UsageError with one line otherwise."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"--out {str(out)!r} cannot be created ({e.strerror or type(e).__name__})") from None
    probe = out / f".write-test-{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise UsageError(f"--out {str(out)!r} is not writable ({e.strerror or type(e).__name__})") from None


class _SigtermHalts:
    """While active (main thread only), the first SIGTERM raises ``Terminated``; later ones are ignored."""

    def __init__(self):
        self.received = False
        self._previous = None

    def _handler(self, signum, frame):
        if self.received:
            return
        self.received = True
        raise Terminated()

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._handler)
        return self

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)
        return False


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse would print the usage block and exit; we want one line
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    defaults = TreeConfig()
    p = _Parser(prog="python -m executive.run", description=__doc__,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tree", default="fold_tshirt", help="tree to run: " + ", ".join(known_trees()))
    p.add_argument("--fabric", choices=FABRICS, default=None,
                   help="garment (default: the --garment file's type, else the tree's own)")
    p.add_argument("--garment", type=Path, default=None,
                   help="a garment file (TOML: type and dimensions, e.g. garments/towel-large.toml) instead of "
                        "the fabric's default garment; refused if it does not fit the camera's view or the arms' reach")
    p.add_argument("--init", choices=INITS, default="crumpled", help="seeded initial cloth state")
    p.add_argument("--init-file", type=Path, default=None,
                   help="start from a saved cloth state (a run folder's cloth_NN.npz) instead of --init")
    p.add_argument("--seed", type=int, default=defaults.seed, help="seeds the initial state and the Eq. 3 draws")
    p.add_argument("--max-actions", type=int, default=defaults.unfold.max_actions,
                   help="action budget for the whole episode (paper: 20)")
    p.add_argument("--policy", default="multi",
                   help="primitive policy: " + ", ".join(POLICY_MODES) + " (multi = Eq. 3 + Eq. 4; the others are "
                        "the paper's single-primitive / quasi-static baselines)")
    p.add_argument("--s1", type=float, default=defaults.unfold.policy.s1, help="Eq. 3 threshold S1")
    p.add_argument("--s2", type=float, default=defaults.unfold.policy.s2, help="Eq. 3 threshold S2 / unfold gate")
    p.add_argument("--paper-gate", action="store_true",
                   help="the paper's unfold loop exactly: gate = coverage > S2 and keypoints seen (no towel "
                        "flat bar of 0.9), no stall-escape fling, no quasi-static override when the body lies "
                        "registered in place, no folded-edge fling of a towel, no centre-line flings withheld, "
                        "Eq. 4 drags whenever d_ss < d0 (no 10 %% tolerance) (all six are our additions, on by "
                        "default)")
    p.add_argument("--line-fling-below", type=float, default=defaults.unfold.line_fling.max_coverage,
                   metavar="C",
                   help="flings held at the mask's extremes on a line through its centre (no towel edge known) "
                        "only below coverage C; above it such an action becomes a pick & place (towel; inf: at any "
                        "coverage)")
    # Enforced by default: since the simulator keeps a motion that began with physics physical to its
    # end, the measured joints stayed within the limits over the towel evaluation row and the
    # development census (docs/results/towel-crumpled-fold-eval, census-towel-crumpled).
    p.add_argument("--monitor", choices=("enforce", "record", "off"), default="enforce",
                   help="the motion monitor on every executed control step (joint position, velocity, "
                        "acceleration limits and clearance): enforce stops both arms and fails the skill, record "
                        "only counts (the summary's motion_monitor)")
    p.add_argument("--no-restore", action="store_true",
                   help="quasi-static candidates from the mask outline only, without the ones that carry a "
                        "misplaced part to its place on the registered flat template (the baseline)")
    p.add_argument("--fold-carry", choices=TOWEL_FOLD_CARRIES, default=defaults.towel_fold.carry,
                   help="how a towel fold carries its two picked corners: longer (both by one vector, the "
                        "corner-to-corner vectors' mean direction at the longer one's length: the held edge keeps "
                        "its direction) or corners (each onto its own opposite corner)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default runs/<tree>-<UTC time>/)")
    p.add_argument("--rerun", type=Path, default=None, metavar="FILE.rrd",
                   help="also record the episode for the Rerun viewer (images, mask, keypoints, grasps, joints, "
                        "tool paths, coverage, tree statuses on the simulated clock; needs the rerun extra); "
                        "replay with `rerun FILE.rrd`")
    p.add_argument("--gui", action="store_true", help="show the pybullet GUI")
    p.add_argument("--park", choices=("retract", "home"), default="retract",
                   help="arm pose between actions: retract (out of the overhead view) or the kinematics home")
    p.add_argument("--dump-only", action="store_true", help="write the tree dumps and exit without running")
    p.add_argument("--keypoint-weights", type=Path, default=None,
                   help="keypoint UNet weights (default: the shipped perception/weights/keypoints_unet.pt)")
    p.add_argument("--heuristic-keypoints", action="store_true",
                   help="use the geometric keypoint heuristic (the baseline) instead of the UNet")
    p.add_argument("--grasp-weights", type=Path, default=None,
                   help="learned grasp-policy weights (default: the geometric baseline)")
    return p


@dataclass(frozen=True)
class RunOptions:
    tree: str
    fabric: str
    init: str
    seed: int
    out_dir: Path
    gui: bool
    dump_only: bool
    config: TreeConfig
    keypoint_weights: Path | None = None
    grasp_weights: Path | None = None
    park: str = "retract"
    init_file: Path | None = None
    monitor: str = "enforce"
    argv: tuple[str, ...] = ()  # the command line, for the summary's provenance
    garment: object = None  # a --garment file's spec (sim.garments); None: the fabric's default garment
    rerun: Path | None = None  # --rerun: the .rrd file to record the episode into


def parse_options(argv: list[str] | None) -> RunOptions:
    """Validated options; raises UsageError / UnknownTree / ConfigError with a one-line message."""
    argv = tuple(sys.argv[1:] if argv is None else argv)
    a = build_parser().parse_args(argv)
    if a.tree not in known_trees():
        raise UnknownTree(a.tree)
    garment = None
    if a.garment is not None:
        from executive.cell import garment_from_file

        garment = garment_from_file(a.garment)
        if a.fabric is not None and a.fabric != garment.kind:
            raise UsageError(f"--garment {str(a.garment)!r} is a {garment.kind}, --fabric says {a.fabric}")
    fabric = a.fabric or (garment.kind if garment is not None else default_fabric(a.tree))
    if fabric != default_fabric(a.tree):
        try:
            _check_tree_takes(a.tree, fabric)
        except ConfigError as e:
            raise UsageError(f"--garment {str(a.garment)!r} is a {fabric}, but {e}" if garment is not None
                             else str(e)) from None
    if a.init in ("tucked_sleeve", "sleeve_over") and fabric != "tshirt":
        raise UsageError(f"--init {a.init} needs a tshirt, not a {fabric}")
    if a.init_file is not None and not a.init_file.is_file():
        raise UsageError(f"--init-file {str(a.init_file)!r} does not exist")
    if a.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {a.seed}")
    if a.max_actions < 1:
        raise UsageError(f"--max-actions must be >= 1, got {a.max_actions}")
    base = TreeConfig()
    unfold = replace(base.unfold, max_actions=a.max_actions,
                     policy=PrimitivePolicyConfig(s1=a.s1, s2=a.s2, mode=a.policy))
    if a.paper_gate:
        unfold = replace(unfold, flat_gate=PAPER_GATE, stall_escape=replace(unfold.stall_escape, enabled=False),
                         policy=replace(unfold.policy, drag_below_ratio=1.0))
    if not (a.line_fling_below >= 0):  # NaN too
        raise UsageError(f"--line-fling-below must be a coverage >= 0 (or inf), got {a.line_fling_below}")
    unfold = replace(unfold, line_fling=replace(unfold.line_fling, max_coverage=None
                                                if math.isinf(a.line_fling_below) else a.line_fling_below))
    if a.paper_gate:
        unfold = replace(unfold, body_in_place=replace(unfold.body_in_place, enabled=False),
                         folded_edge=replace(unfold.folded_edge, enabled=False),
                         line_fling=replace(unfold.line_fling, max_coverage=None))
    if a.no_restore:
        unfold = replace(unfold, restore=None)
    config = replace(base, seed=a.seed, unfold=unfold, towel_fold=replace(base.towel_fold, carry=a.fold_carry))
    out = a.out or Path("runs") / f"{a.tree}-{datetime.now(timezone.utc):%Y%m%d-%H%M%S}"
    from executive.weights import keypoint_weights_option

    keypoint_weights = keypoint_weights_option(a.keypoint_weights, a.heuristic_keypoints)
    return RunOptions(a.tree, fabric, a.init, a.seed, out, a.gui, a.dump_only, config, keypoint_weights,
                      a.grasp_weights, a.park, argv=argv, init_file=a.init_file, monitor=a.monitor, garment=garment,
                      rerun=a.rerun)


def _check_tree_takes(tree: str, fabric: str) -> None:
    """Refuse a fabric the tree does not run now rather than after the cell is built (minutes for a
    new garment's states): the tree factory is what knows, and building the tree alone takes a second."""
    from trees.registry import factory

    factory(tree)(fabric=fabric)


def _default_recorder(options: RunOptions, cell):
    # imported here, as the cell's parts are: rerun_log itself imports rerun-sdk only for --rerun
    from executive.rerun_log import recorder_for

    return recorder_for(options.rerun, cell.backend, cell.setup_kwargs.get("dual_arm"),
                        name=f"{options.tree}: {options.fabric} from {options.init}, seed {options.seed}")


@dataclass(frozen=True)
class Services:
    """How the executive gets its parts; the defaults are the real ones, tests inject fakes."""

    perception: Callable[[RunOptions], object]  # -> trees.deps.PerceptionKit
    leaves: Callable[[], object] | None  # -> trees.deps.SkillLeaves (None: the tree's default)
    cell: Callable[[RunOptions, object], object]  # (options, perception) -> executive.cell.Cell
    emit: Callable[[str], None] = print
    # (options, cell) -> executive.rerun_log.EpisodeRecorder, fed every observation and tick
    recorder: Callable[[RunOptions, object], object] = _default_recorder


def _default_perception(options: RunOptions):
    from executive.weights import perception_for

    return perception_for(options.keypoint_weights, options.grasp_weights)


def _default_cell(options: RunOptions, perception):
    from executive.cell import CellRequest, build_sim_cell

    return build_sim_cell(CellRequest(options.fabric, options.init, options.seed, options.gui, options.park,
                                      options.init_file, options.monitor, garment=options.garment),
                          perception)


def default_services() -> Services:
    return Services(perception=_default_perception, leaves=None, cell=_default_cell)


def main(argv: list[str] | None = None, services: Services | None = None) -> int:
    with _SigtermHalts() as sigterm:
        try:
            rc = _main(argv, services)
        except KeyboardInterrupt:  # outside the tick loop (which halts and reports by itself)
            print("error: terminated (SIGTERM)" if sigterm.received else "error: interrupted", file=sys.stderr)
            rc = EXIT_INTERRUPTED
    # The episode reports a SIGTERM as it reports Ctrl-C; the exit code tells them apart.
    return EXIT_TERMINATED if sigterm.received and rc == EXIT_INTERRUPTED else rc


def _main(argv, services) -> int:
    services = services or default_services()
    try:
        options = parse_options(argv)
        perception = services.perception(options)
        check_out_dir(options.out_dir)
        if options.rerun is not None:
            from executive.rerun_log import check_target

            check_target(options.rerun)
    except FabricFoldError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    from executive.episode import run_episode

    try:
        return run_episode(options, perception, services)
    except FabricFoldError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE if isinstance(e, (ConfigError, MissingWeights)) else EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
