"""Dry-run world benchmarks.

    python -m benchmarks.sim                 # ms per physics step + scripted-episode real-time factor
    python -m benchmarks.sim --levers        # same episode with each speed lever switched off
    python -m benchmarks.sim --resolution [--trials 5] [--seed-start 0] [--episode place|fling] [--fork-dir DIR] [--log F]
                                             # mean final coverage over seeded starts: default vs 2x finer mesh
    python -m benchmarks.sim --replay DIR [--grasp-layer-spread 0.03]
                                             # the fling episode's pick & place alone, from --fork-dir's states
    python -m benchmarks.sim --stability [--seeds 50] [--state crumpled] [--log run.jsonl]
                                             # explosions / fall-through over seeds (resumable log)
    python -m benchmarks.sim --agreement [--states 10]  # camera-mask vs mesh coverage per garment
    python -m benchmarks.sim --drift [--seeds 10] [--garment tshirt]
                                             # how far untouched crumpled piles slide in 2 s of raw physics

Numbers depend on CPU load; on a shared machine say so when quoting them.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinematics.errors import ConfigError, FabricFoldError
from sim.errors import ClothUnstable
from sim.garments import GarmentSpec, TowelSpec, TShirtSpec, make_mesh
from sim.proxy import ProxyGripper, move_together
from sim.scripted import ScriptedArms
from sim.coverage import camera_coverage
from sim.states import InitialStates, StateCache, StateConfig, StateGenerator, states_for
from sim.drift import untouched_drift
from sim.tangles import thread_report
from sim.world import PybulletWorld, WorldConfig, stability_problem

# Two grasp points near the edge facing the front camera, and one point to pick & place.
_EPISODE_POINTS = {
    "towel": (("corner4", "corner3"), "corner2"),
    "tshirt": (("left_waist", "right_waist"), "right_sleeve"),
}


def _spec(kind: str, edge_scale: float = 1.0) -> GarmentSpec:
    base = TowelSpec() if kind == "towel" else TShirtSpec()
    return dataclasses.replace(base, edge_m=base.edge_m * edge_scale)


def step_cost(kind: str, n_steps: int = 240) -> dict:
    """ms per physics step with the cloth lying on the table and hanging from two proxies."""
    with PybulletWorld(WorldConfig(garment=_spec(kind))) as w:
        nodes = w.cloth_nodes_m()
        nodes[:, 2] += 0.01  # a small drop, so contacts are being resolved rather than asleep
        w.set_cloth_state(nodes)
        t = time.perf_counter()
        w.step_physics(n_steps)
        on_table = (time.perf_counter() - t) / n_steps * 1e3
        kp = w.garment.keypoints
        a, b = (ProxyGripper(w) for _ in range(2))
        a.grab_node(kp[_EPISODE_POINTS[kind][0][0]])
        b.grab_node(kp[_EPISODE_POINTS[kind][0][1]])
        move_together(w, [(a, a.position_m + [0.05, 0, 0.6]), (b, b.position_m + [-0.05, 0, 0.6])], 1.0)
        w.step_physics(round(1.0 / w.physics_dt_s))
        t = time.perf_counter()
        w.step_physics(n_steps)
        hanging = (time.perf_counter() - t) / n_steps * 1e3
        return {"kind": kind, "nodes": w.garment.n_nodes, "hz": w.config.physics_rate_hz,
                "self_collision": w.config.cloth_params.self_collision,
                "ms_on_table": on_table, "ms_hanging": hanging}


@dataclass(frozen=True)
class EpisodeResult:
    kind: str
    label: str
    nodes: int
    sim_s: float
    wall_s: float
    cpu_s: float  # this process's CPU time: less sensitive than wall time to other users' load
    physics_steps: int
    coverage_after_fling: float
    coverage_final: float

    @property
    def rtf(self) -> float:
        return self.sim_s / self.wall_s


def _seeded_flat(w, seed: int | None) -> None:
    """The ``flat`` initial state of ``seed`` (small random yaw and shift), or the exact flat mesh."""
    if seed is not None:
        StateGenerator(StateConfig(fresh_process=False)).generate(w, "flat", seed)


def _fling_then_settle(w, arms, kind: str, settle) -> None:
    """Grasp two edge points, lift, fling forward and back down, release, settle."""
    (kp_left, kp_right), _ = _EPISODE_POINTS[kind]
    kp = w.keypoint_positions_m()
    pl, pr = kp[kp_left], kp[kp_right]
    arms.move({"left": pl + [0, 0, 0.08], "right": pr + [0, 0, 0.08]})
    arms.move({"left": pl + [0, 0, 0.004], "right": pr + [0, 0, 0.004]})
    caught = [w.close_gripper(a).caught_cloth for a in ("left", "right")]
    if not all(caught):
        raise FabricFoldError(f"episode grasp missed the cloth: {caught}")
    half = 0.9 * abs(pr[0] - pl[0]) / 2
    arms.move({"left": [-half, -0.15, 0.45], "right": [half, -0.15, 0.45]})
    w.hold(0.3, until_settled=False)
    while w.step():
        pass
    arms.move_through([{"left": [-half, 0.12, 0.42], "right": [half, 0.12, 0.42]},
                       {"left": [-half, -0.10, 0.15], "right": [half, -0.10, 0.15]},
                       {"left": [-half, -0.18, 0.06], "right": [half, -0.18, 0.06]}])
    w.open_gripper("left")
    w.open_gripper("right")
    settle()


@dataclass(frozen=True)
class PickPlaceTrace:
    """What one pick & place of the episode's keypoint did (coverage is the mesh's, Eq. 1)."""

    caught_nodes: int
    caught_rest_spread_m: float  # largest flat-cloth distance of a caught node from the picked node
    coverage_before: float
    coverage_lifted: float  # held 0.12 m over the goal
    coverage_released: float  # right after the gripper opened 2 cm over the goal
    coverage_final: float


PLACE_GOALS = ("flat", "fitted")


def fitted_flat_position_m(nodes_m: np.ndarray, flat_nodes_m: np.ndarray, node: int) -> np.ndarray:
    """Where ``node`` lies on the flat garment moved rigidly (shift + yaw, least squares over all
    nodes' xy) onto the cloth as it lies now: its flat position relative to the rest of the cloth."""
    now, flat = np.asarray(nodes_m, dtype=float)[:, :2], np.asarray(flat_nodes_m, dtype=float)
    c_now, c_flat = now.mean(axis=0), flat[:, :2].mean(axis=0)
    u, _, vt = np.linalg.svd((flat[:, :2] - c_flat).T @ (now - c_now))
    d = np.sign(np.linalg.det(u @ vt))  # a rotation, never a mirror image
    rot = (u @ np.diag([1.0, d]) @ vt).T
    return np.array([*(rot @ (flat[node, :2] - c_flat) + c_now), flat[node, 2]])


def _pick_place_then_settle(w, arms, kind: str, settle, place_goal: str = "flat") -> PickPlaceTrace:
    """Pick the episode's keypoint, carry it 0.12 m up to its goal, lower to 2 cm, release, settle.
    ``place_goal``: ``"flat"`` its position on the flat garment in the world (the default; after a
    fling that left the towel shifted this pushes the corner into the cloth),
    ``"fitted"`` its flat position relative to the cloth as it lies now (``fitted_flat_position_m``)."""
    if place_goal not in PLACE_GOALS:
        raise ConfigError(f"place_goal must be one of {PLACE_GOALS}, got {place_goal!r}")
    _, kp_place = _EPISODE_POINTS[kind]
    before = w.mesh_coverage()
    node = w.garment.keypoints[kp_place]
    pick = w.cloth_nodes_m()[node]
    goal = w.flat_nodes_m()[node] if place_goal == "flat" else \
        fitted_flat_position_m(w.cloth_nodes_m(), w.flat_nodes_m(), node)
    arm = "right" if goal[0] >= 0 else "left"
    arms.move({"left": [-0.35, 0.0, 0.3], "right": [0.35, 0.0, 0.3]})
    arms.move({arm: pick + [0, 0, 0.08]})
    arms.move({arm: pick + [0, 0, 0.004]})
    if not w.close_gripper(arm).caught_cloth:
        return PickPlaceTrace(0, 0.0, before, before, before, w.mesh_coverage())
    held = list(w.held_nodes(arm))
    flat = w.flat_nodes_m()
    spread = float(np.linalg.norm(flat[held] - flat[node], axis=1).max())
    arms.move({arm: pick + [0, 0, 0.12]})
    arms.move({arm: goal + [0, 0, 0.12]})
    lifted = w.mesh_coverage()
    arms.move({arm: goal + [0, 0, 0.02]})
    w.open_gripper(arm)
    released = w.mesh_coverage()
    settle()
    return PickPlaceTrace(len(held), spread, before, lifted, released, w.mesh_coverage())


def scripted_episode(config: WorldConfig, label: str = "default", early_settle: bool = True,
                     start_seed: int | None = None, fork_path: Path | None = None) -> EpisodeResult:
    """Flat start (``start_seed``: the seeded ``flat`` state); grasp two edge points, lift, fling
    forward and back down, release, settle; pick a keypoint and place it at its flat position; settle.
    ``fork_path``: save the cloth nodes (.npy) right after the fling's settle, so the pick & place
    can be replayed from there (``replay_pick_place``) without re-running the fling.

    Why the 2x finer towel's pick & place loses more (``--fork-dir`` then ``--replay``): (1) the
    fling leaves the towel shifted, more on the finer mesh, and the corner goes back to its flat
    position IN THE WORLD, i.e. a few cm into the cloth, whose slack buckles (``place_goal="fitted"``
    removes most of that loss); (2) the finer mesh can land with a corner tucked under a flap or
    an edge rolled, which the default mesh cannot form, and the pinch then holds the flap too. A
    real gripper closing there would hold the flap as well, so neither calls for a change to the
    world model."""
    kind = config.garment.kind
    with PybulletWorld(config) as w:
        arms = ScriptedArms(w)
        hold_s = 2.5
        _seeded_flat(w, start_seed)

        def settle():
            w.hold(hold_s, until_settled=early_settle)
            while w.step():
                pass

        w.settle(1.0)
        t_wall, t_cpu, t_sim, steps0 = time.perf_counter(), time.process_time(), w.time_s(), w.n_physics_steps
        _fling_then_settle(w, arms, kind, settle)
        cov_fling = w.mesh_coverage()
        if fork_path is not None:
            np.save(fork_path, w.cloth_nodes_m())
        _pick_place_then_settle(w, arms, kind, settle)
        problem = stability_problem(w.cloth_nodes_m(), max_sink_m=0.01)
        if problem:
            raise ClothUnstable(f"{kind} episode ended with {problem}")
        return EpisodeResult(kind, label, w.garment.n_nodes, w.time_s() - t_sim, time.perf_counter() - t_wall,
                             time.process_time() - t_cpu, w.n_physics_steps - steps0, cov_fling, w.mesh_coverage())


def replay_pick_place(config: WorldConfig, nodes_m: np.ndarray, early_settle: bool = True,
                      place_goal: str = "flat") -> PickPlaceTrace:
    """The episode's pick & place alone, from cloth nodes saved after the fling (``fork_path``),
    in a fresh world with the arms at home (they touch cloth only through grasp anchors)."""
    with PybulletWorld(config) as w:
        arms = ScriptedArms(w)
        w.set_cloth_state(nodes_m)

        def settle():
            w.hold(2.5, until_settled=early_settle)
            while w.step():
                pass

        return _pick_place_then_settle(w, arms, config.garment.kind, settle, place_goal)


def _print_episode(r: EpisodeResult) -> None:
    print(f"  {r.kind:6s} {r.label:28s} nodes {r.nodes:4d}  sim {r.sim_s:5.1f} s  wall {r.wall_s:6.1f} s  "
          f"RTF {r.rtf:5.2f} (sim/CPU {r.sim_s / r.cpu_s:5.2f})  physics steps {r.physics_steps:5d}  coverage after fling {r.coverage_after_fling:.3f}"
          f"  final {r.coverage_final:.3f}", flush=True)


def run_speed(kinds) -> None:
    print("ms per physics step (cloth resting on the table after a 1 cm drop / hanging from two points):")
    for kind in kinds:
        c = step_cost(kind)
        print(f"  {c['kind']:6s} {c['nodes']:4d} nodes  {c['hz']:.0f} Hz  self-collision {c['self_collision']!s:5s}"
              f"  on table {c['ms_on_table']:6.2f} ms   hanging {c['ms_hanging']:6.2f} ms", flush=True)
    print("scripted episode (grasp, lift, fling, settle, pick & place, settle), all levers on:")
    for kind in kinds:
        _print_episode(scripted_episode(WorldConfig(garment=_spec(kind))))


def run_levers(kinds) -> None:
    print("scripted episode with each lever switched off (same start, same script):")
    for kind in kinds:
        spec = _spec(kind)
        _print_episode(scripted_episode(WorldConfig(garment=spec), "all levers on"))
        _print_episode(scripted_episode(WorldConfig(garment=spec, skip_resting_physics=False),
                                        "no kinematic/resting skip"))
        _print_episode(scripted_episode(WorldConfig(garment=spec), "no early settle (fixed 2.5 s)",
                                        early_settle=False))
        if kind == "tshirt":
            from sim.cloth import ClothParams
            _print_episode(scripted_episode(WorldConfig(garment=spec, cloth=ClothParams(self_collision=False)),
                                            "self-collision off, 240 Hz"))


@dataclass(frozen=True)
class PlaceResult:
    kind: str
    label: str
    nodes: int
    seed: int
    coverage_lifted: float  # while the corner is held 0.12 m up over its target
    coverage_final: float
    wall_s: float


# A corner folded 60 % of the way to the garment centre: one grasp, no fling, nothing chaotic.
_PLACE_POINT = {"towel": "corner3", "tshirt": "right_waist"}


def place_episode(config: WorldConfig, seed: int, label: str = "default") -> PlaceResult:
    """Seeded flat start; grasp a corner, lift 0.12 m, carry it 60 % of the way to the garment
    centre, lower to 2 cm, release, settle."""
    kind = config.garment.kind
    with PybulletWorld(config) as w:
        t_wall = time.perf_counter()
        arms = ScriptedArms(w)
        _seeded_flat(w, seed)
        node = w.garment.keypoints[_PLACE_POINT[kind]]
        nodes = w.cloth_nodes_m()
        start, centre = nodes[node], nodes.mean(axis=0)
        target = start + 0.6 * (centre - start)
        arm = "right" if start[0] >= 0 else "left"
        arms.move({arm: start + [0, 0, 0.08]})
        arms.move({arm: start + [0, 0, 0.004]})
        if not w.close_gripper(arm).caught_cloth:
            raise FabricFoldError(f"place episode grasp missed the {kind}")
        arms.move({arm: start + [0, 0, 0.12]})
        arms.move({arm: [target[0], target[1], 0.12]})
        lifted = w.mesh_coverage()
        arms.move({arm: [target[0], target[1], 0.02]})
        w.open_gripper(arm)
        w.settle(2.5)
        problem = stability_problem(w.cloth_nodes_m(), max_sink_m=0.01)
        if problem:
            raise ClothUnstable(f"{kind} place episode ended with {problem}")
        return PlaceResult(kind, label, w.garment.n_nodes, seed, lifted, w.mesh_coverage(),
                           time.perf_counter() - t_wall)


def _mean_se(x) -> tuple[float, float]:
    x = np.asarray(x, dtype=float)
    return float(x.mean()), float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan")


def _compare(what: str, coarse, fine, tolerance: float = 0.03) -> bool:
    (mc, sc), (mf, sf) = _mean_se(coarse), _mean_se(fine)
    diff, se = mc - mf, float(np.hypot(sc, sf))
    paired = np.asarray(coarse) - np.asarray(fine)
    ok = abs(diff) <= tolerance
    print(f"  {what}: default {mc:.3f} +- {sc:.3f} (SE), 2x finer {mf:.3f} +- {sf:.3f}; "
          f"difference of means {diff:+.3f} +- {se:.3f}; per-seed |difference| mean {np.abs(paired).mean():.3f} "
          f"max {np.abs(paired).max():.3f}  -> {'within' if ok else 'OUTSIDE'} {tolerance}", flush=True)
    return ok


def _resolution_config(kind: str, scale: float, **world) -> WorldConfig:
    """The resolution benchmark's world for ``scale`` x the default edge (finer than default: 480 Hz)."""
    return WorldConfig(garment=_spec(kind, scale), physics_hz=480.0 if scale < 1 else None, **world)


def fork_file(fork_dir: Path, kind: str, edge_m: float, seed: int) -> Path:
    """Where ``--fork-dir`` keeps the cloth of one (garment, mesh edge, seed) after the fling."""
    return Path(fork_dir) / f"{kind}_edge{edge_m * 1000:.2f}mm_seed{seed}.npy"


def parse_fork_file(path: Path) -> tuple[str, float, int]:
    """(kind, edge scale against the default mesh, seed) of a ``fork_file`` name."""
    try:
        kind, edge, seed = Path(path).stem.split("_")
        if kind not in _EPISODE_POINTS:
            raise KeyError(kind)
        scale = float(edge.removeprefix("edge").removesuffix("mm")) / 1000 / _spec(kind).edge_m
        return kind, scale, int(seed.removeprefix("seed"))
    except (ValueError, KeyError) as e:
        raise FabricFoldError(f"not a saved fling state name (towel_edge12.50mm_seed1.npy): {path}") from e


def run_replay(fork_dir, layer_spread_m: float | None = None, place_goal: str = "flat") -> None:
    """The fling episode's pick & place alone, from every cloth saved by ``--resolution --fork-dir``,
    with what the grasp caught (``--grasp-layer-spread`` overrides ``WorldConfig.grasp_layer_spread_m``)."""
    files = sorted(Path(fork_dir).glob("*_edge*mm_seed*.npy"))
    if not files:
        raise FabricFoldError(f"no saved fling states (*_edge*mm_seed*.npy) in {fork_dir}")
    print(f"pick & place replayed from the cloth saved after the fling's settle ({fork_dir}); "
          f"grasp layer spread {'default' if layer_spread_m is None else f'{layer_spread_m} m'}, "
          f"place goal {place_goal}:", flush=True)
    world = {} if layer_spread_m is None else {"grasp_layer_spread_m": layer_spread_m}
    for f in files:
        kind, scale, seed = parse_fork_file(f)
        cfg = _resolution_config(kind, scale, **world)
        t = time.perf_counter()
        r = replay_pick_place(cfg, np.load(f), place_goal=place_goal)
        print(f"  {kind:6s} edge {cfg.garment.edge_m * 1000:4.1f} mm seed {seed}  caught {r.caught_nodes:3d} nodes, up to "
              f"{r.caught_rest_spread_m * 100:4.1f} cm apart on the flat cloth  coverage before {r.coverage_before:.3f} "
              f"lifted {r.coverage_lifted:.3f} released {r.coverage_released:.3f} final {r.coverage_final:.3f}  "
              f"({time.perf_counter() - t:.0f} s wall)", flush=True)


def _read_resolution_log(path) -> dict:
    """{(kind, episode, edge scale, seed): final coverage} from a ``--resolution --log`` file."""
    done = {}
    if path is not None and Path(path).exists():
        for line in Path(path).read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                done[(r["kind"], r["episode"], r["edge_scale"], r["seed"])] = r["coverage_final"]
    return done


def run_resolution(kinds, trials: int, episodes=("place", "fling"), fork_dir=None, seed_start: int = 0,
                   log_path=None) -> bool:
    """Mean final coverage over ``trials`` seeded flat starts, default mesh vs 2x finer (half the
    edge, 480 Hz). The fling episode is chaotic (one trajectory says little), the corner place is not.
    ``fork_dir``: save each fling episode's cloth after the fling's settle there (``run_replay``).
    ``log_path``: a JSON-lines record per episode; a rerun skips the episodes it holds (a 2x finer
    fling episode takes minutes)."""
    seeds = range(seed_start, seed_start + trials)
    print(f"coverage after the same episodes, seeds {seeds.start}..{seeds.stop - 1} (seeded flat starts): default "
          "mesh vs 2x finer (half the edge length, 480 Hz):", flush=True)
    done = _read_resolution_log(log_path)
    all_ok = True
    for kind in kinds:
        finals = {}
        for scale, label in ((1.0, "default mesh"), (0.5, "2x finer mesh")):
            cfg = _resolution_config(kind, scale)
            k = cfg.cloth_params.springs_for(make_mesh(cfg.garment))
            print(f"  {kind:6s} {label:14s} edge {cfg.garment.edge_m * 1000:.1f} mm loads springs: elastic "
                  f"{k.elastic_n_per_m:g} N/m, damping {k.damping_n_s_per_m:g} N s/m, bending {k.bending_n_per_m:g} N/m "
                  "(sim.material)", flush=True)
            for seed in seeds:
                for ep in ("place", "fling"):
                    if ep not in episodes:
                        continue
                    key = (kind, ep, scale, seed)
                    if key in done:
                        finals.setdefault((ep, scale), []).append(done[key])
                        print(f"  {kind:6s} {label:14s} {ep} seed {seed}  final {done[key]:.3f}  (from {log_path})")
                        continue
                    if ep == "place":
                        r = place_episode(cfg, seed, label)
                        final = r.coverage_final
                        print(f"  {kind:6s} {label:14s} place seed {seed}  nodes {r.nodes:4d}  coverage lifted "
                              f"{r.coverage_lifted:.3f} final {r.coverage_final:.3f}  ({r.wall_s:.0f} s wall)", flush=True)
                    else:
                        fork = None if fork_dir is None else fork_file(fork_dir, kind, cfg.garment.edge_m, seed)
                        e = scripted_episode(cfg, f"{label} seed {seed}", start_seed=seed, fork_path=fork)
                        final = e.coverage_final
                        _print_episode(e)
                    finals.setdefault((ep, scale), []).append(final)
                    if log_path is not None:
                        with open(log_path, "a") as f:
                            f.write(json.dumps({"kind": kind, "episode": ep, "edge_scale": scale, "seed": seed,
                                                "coverage_final": final}) + "\n")
        for ep in episodes:
            all_ok &= _compare(f"{kind} {ep} episode final coverage", finals[(ep, 1.0)], finals[(ep, 0.5)])
    return all_ok


def _read_log(path) -> dict:
    """{(kind, state, seed): record} from a JSON-lines stability log (a missing file is empty)."""
    done = {}
    if path is None or not Path(path).exists():
        return done
    for line in Path(path).read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            done[(r["kind"], r["state"], r["seed"])] = r
    return done


def stability_record(gen, cache, world, kind: str, name: str, seed: int) -> dict:
    """Generate one state in a fresh process and judge it; a stable one is cached for evaluations."""
    t0 = time.perf_counter()
    try:
        nodes, cov = gen.generate_fresh(world, name, seed)
        problem = stability_problem(nodes, max_sink_m=0.01)
        low_m = float(nodes[:, 2].min())
        threads = thread_report(nodes, world.garment.triangles, world.flat_nodes_m()).threaded_edges
        if not problem:
            cache.save(world, name, seed, nodes, cov)
    except ClothUnstable as e:
        problem, cov, low_m, threads = str(e), float("nan"), float("nan"), -1
    return {"kind": kind, "state": name, "seed": seed, "problem": problem, "coverage": cov,
            "lowest_node_m": low_m, "threaded_edges": threads, "wall_s": time.perf_counter() - t0}


def _threads_summary(recs) -> str:
    """Threaded edges (sim.tangles) per state; logs written before they were counted lack them."""
    t = [r["threaded_edges"] for r in recs if r.get("threaded_edges", -1) >= 0]
    if not t:
        return "threaded edges n/a"
    return f"threaded edges median {np.median(t):.0f} max {max(t)} (states with any: {sum(x > 0 for x in t)})"


def _off_target(name: str, cov: float, cfg: StateConfig) -> bool:
    if not np.isfinite(cov):
        return False
    return {"crumpled": cov > cfg.crumpled_max_coverage,
            "mild": not cfg.mild_min_coverage <= cov <= cfg.mild_max_coverage,
            "tucked_sleeve": cov < cfg.tucked_min_coverage}.get(name, False)


def run_stability(kinds, seeds: int, names=None, log_path=None, seed_start: int = 0) -> int:
    """Each seed is logged (JSON lines) as it finishes; a rerun with the same log skips what it holds."""
    print(f"stability: seeds {seed_start}..{seed_start + seeds - 1} per garment and state (explosion = "
          "non-finite/flung nodes; fall-through = nodes > 1 cm under the table top after settling, or "
          "> 5 cm at any step); every state generated in a fresh process", flush=True)
    failures = 0
    gen, cache = StateGenerator(), StateCache()
    done = _read_log(log_path)
    for kind in kinds:
        cfg = WorldConfig(garment=_spec(kind))
        with PybulletWorld(cfg) as w:
            for name in states_for(kind):
                if names and name not in names:
                    continue
                recs, t0 = [], time.perf_counter()
                for seed in range(seed_start, seed_start + seeds):
                    rec = done.get((kind, name, seed))
                    if rec is None:
                        rec = stability_record(gen, cache, w, kind, name, seed)
                        if log_path is not None:
                            with open(log_path, "a") as f:
                                f.write(json.dumps(rec) + "\n")
                    recs.append(rec)
                c = np.array([r["coverage"] for r in recs], dtype=float)
                bad = [r for r in recs if r["problem"]]
                off = sum(_off_target(name, r["coverage"], gen.config) for r in recs)
                lows = np.array([r["lowest_node_m"] for r in recs], dtype=float)
                print(f"  {kind:6s} {name:13s} seeds {len(recs):3d}  unstable {len(bad):2d}  off coverage target "
                      f"{off:2d}  coverage min {np.nanmin(c):.3f} median {np.nanmedian(c):.3f} max {np.nanmax(c):.3f}"
                      f"  lowest node {np.nanmin(lows) * 100:+.1f} cm  {_threads_summary(recs)}  "
                      f"({sum(r['wall_s'] for r in recs):.0f} s wall, {time.perf_counter() - t0:.0f} s this run)",
                      flush=True)
                for r in bad:
                    print(f"      seed {r['seed']}: {r['problem']}")
                failures += len(bad)
    print(f"total unstable: {failures}")
    return failures


def run_drift(kinds, seeds: int, seed_start: int = 0, duration_s: float = 2.0, limit_m: float = 0.05) -> int:
    """Each seeded crumpled state (from the cache, generated if missing) left alone on the table
    for ``duration_s`` of raw physics: how far its centre of mass slides (``sim.drift``). Returns
    the number of piles that slid more than ``limit_m`` or broke. One pile's figure is chaotic and
    depends on what the process simulated before (the same seed can slide millimetres in a fresh
    process and decimetres after other simulations), so read the counts, not single seeds."""
    bad = 0
    states = InitialStates()
    for kind in kinds:
        with PybulletWorld(WorldConfig(garment=_spec(kind))) as w:
            drifts, broken = [], []
            for seed in range(seed_start, seed_start + seeds):
                try:
                    nodes = states.apply(w, "crumpled", seed).nodes_m
                except ClothUnstable as e:  # the state itself could not be made (stability's business)
                    broken.append(f"seed {seed}: state generation: {e}")
                    continue
                r = untouched_drift(w, nodes, duration_s)
                drifts.append(r.max_drift_m)
                if r.problem:
                    broken.append(f"seed {seed}: {r.problem}")
                bad += bool(r.problem) or r.max_drift_m > limit_m
            d = np.array(drifts, dtype=float) * 100
            summary = f"median {np.median(d):.1f} cm, max {d.max():.1f} cm" if len(d) else "no pile measured"
            print(f"  {kind:6s} crumpled seeds {len(d)}/{seeds}: centre-of-mass slide in {duration_s:.0f} s {summary}, "
                  f"> {limit_m * 100:.0f} cm: {int((d > limit_m * 100).sum())}, broke: {len(broken)}", flush=True)
            for b in broken:
                print("      " + b)
            bad += sum("state generation" in b for b in broken)
    return bad


def run_agreement(kinds, n_states: int) -> float:
    """Camera-mask coverage (depth above the table) against mesh coverage on cached states."""
    print(f"observed (overhead depth above table) vs mesh coverage, {n_states} states per garment:")
    worst = 0.0
    states = InitialStates()
    for kind in kinds:
        with PybulletWorld(WorldConfig(garment=_spec(kind))) as w:
            q = w.dual_arm.q_home_rad.copy()
            q[0] += np.pi  # shoulders turned away: the camera sees only cloth and table
            q[7] += np.pi
            w.set_joint_positions_rad(q)
            names = states_for(kind)
            for i in range(n_states):
                name, seed = names[i % len(names)], i // len(names)
                st = states.apply(w, name, seed)
                mesh = w.mesh_coverage()
                bases = [(*w.dual_arm.base_pose(a).position_m[:2], 0.12) for a in ("left", "right")]
                seen = camera_coverage(w.capture("overhead"), w.garment.flat_area_m2, exclude_discs_m=bases)
                reach = float(np.abs(w.cloth_nodes_m()[:, :2]).max())
                worst = max(worst, abs(seen - mesh))
                print(f"  {kind:6s} {name:13s} seed {seed:2d}  mesh {mesh:.3f}  camera {seen:.3f}  "
                      f"diff {seen - mesh:+.3f}  cloth max |x|,|y| {reach:.2f} m"
                      f"{'  (cached)' if st.from_cache else ''}", flush=True)
    print(f"max |camera - mesh| = {worst:.3f}")
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.sim", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stability", action="store_true")
    ap.add_argument("--levers", action="store_true")
    ap.add_argument("--resolution", action="store_true")
    ap.add_argument("--agreement", action="store_true", help="camera vs mesh coverage on --states states")
    ap.add_argument("--drift", action="store_true", help="how far untouched crumpled piles slide (--seeds, default 10)")
    ap.add_argument("--states", type=int, default=10)
    ap.add_argument("--seeds", type=int, default=None, help="stability: default 50; drift: default 10")
    ap.add_argument("--trials", type=int, default=5, help="resolution: seeded starts per mesh")
    ap.add_argument("--episode", action="append", choices=("place", "fling"), help="resolution: which episodes")
    ap.add_argument("--seed-start", type=int, default=0, help="stability, drift, resolution: the first seed")
    ap.add_argument("--state", action="append", dest="state_names", help="stability: only these states")
    ap.add_argument("--log", help="stability, resolution: JSON-lines log, one record per seed/episode; resumes from it")
    ap.add_argument("--fork-dir", help="resolution: save each fling episode's cloth after the fling's settle here")
    ap.add_argument("--replay", metavar="DIR", help="replay the fling episode's pick & place from --fork-dir's states")
    ap.add_argument("--grasp-layer-spread", type=float, default=None, help="replay: WorldConfig.grasp_layer_spread_m")
    ap.add_argument("--place-goal", choices=PLACE_GOALS, default="flat",
                    help="replay: the corner's flat position in the world (the episode's) or relative to the cloth now")
    ap.add_argument("--garment", choices=("towel", "tshirt", "both"), default="both")
    a = ap.parse_args(argv)
    kinds = ("towel", "tshirt") if a.garment == "both" else (a.garment,)
    if a.stability:
        return 1 if run_stability(kinds, a.seeds or 50, a.state_names, a.log, a.seed_start) else 0
    if a.agreement:
        return 1 if run_agreement(kinds, a.states) > 0.03 else 0
    if a.drift:
        return 1 if run_drift(kinds, a.seeds or 10, a.seed_start) else 0
    if a.replay:
        run_replay(a.replay, a.grasp_layer_spread, a.place_goal)
        return 0
    if a.levers:
        run_levers(kinds)
    elif a.resolution:
        if a.fork_dir:
            Path(a.fork_dir).mkdir(parents=True, exist_ok=True)
        return 0 if run_resolution(kinds, a.trials, tuple(a.episode or ("place", "fling")), a.fork_dir,
                                   a.seed_start, a.log) else 1
    else:
        run_speed(kinds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
