"""Seeded initial cloth states (the paper's Table 1/2 conditions), cached on disk.

- ``flat``: laid flat, small random yaw and shift;
- ``crumpled``: grab a random point, lift, lower while circling so the cloth piles up, release;
  repeated until coverage <= ``crumpled_max_coverage``;
- ``mild``: from flat, fold a random edge flap inward; coverage >= ``mild_min_coverage``;
- ``half``: from flat, fold edge flaps inward until coverage lies in ``half_coverage`` (the
  paper's S1 sweep starts its T-shirt at coverage 0.5);
- ``tucked_sleeve`` (T-shirt only): one proxy lifts the body's side, another drags a sleeve cuff
  under it, then the body is lowered; coverage >= ``tucked_min_coverage``. Seeds whose
  ``tucked_max_attempts`` all miss get ``StateConfig.tucked_fallback`` attempts: one sleeve, a
  lower lift, the cuff put inside the body's outline, and the sleeve must lie under the body.

A state is a node array keyed by garment spec, cloth material, physics rate, state name, seed and
generator version. Same seed -> same state, bit for bit, because every state is generated in a
fresh Python process (``StateConfig.fresh_process``): with self-collision (T-shirt) pybullet's
result depends on what the *process* simulated before, even across ``disconnect`` / a new client /
``resetSimulation`` (a crumpled T-shirt generated twice in one process differs by centimetres; each
generation repeated in a fresh process reproduces exactly). The towel, without self-collision, is
reproducible even within a process.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from types import MappingProxyType

import numpy as np

from kinematics.errors import ConfigError
from sim.errors import SimError, UnknownName
from sim.garments import TShirtSpec, boundary_nodes
from sim.proxy import ProxyGripper, move_together

# Appended, never reordered: a state's index seeds its random stream.
STATES = ("flat", "crumpled", "mild", "tucked_sleeve", "half", "sleeve_over")
# Bumped (per garment kind) whenever that kind's generation changes, so stale cached states miss.
# The random stream stays seeded by _RNG_STREAM so a change keeps the draws it does not touch.
_GENERATOR_VERSION = MappingProxyType({"towel": 3, "tshirt": 5})
# A state whose generation changed on its own gets its own version, so the kind's other states
# (e.g. the T-shirt's crumpled piles, which take the longest to make) keep their cache keys.
_STATE_VERSION = MappingProxyType({("tshirt", "tucked_sleeve"): 7})
_RNG_STREAM = 1


def default_cache_dir() -> Path:
    """``$FABRICFOLD_CACHE_DIR/states`` if set (CI points it at an empty folder to prove a cold
    start works), else ``~/.cache/fabricfold/states``."""
    root = os.environ.get("FABRICFOLD_CACHE_DIR")
    base = Path(root) if root else Path(os.path.expanduser("~")) / ".cache" / "fabricfold"
    return base / "states"


@dataclass(frozen=True)
class CrumpleConfig:
    """How one garment kind is crumpled: lift a random node ``lift_m`` (uniform range) up, lower it
    while circling at ``radius_m``. ``restart_from_flat``: a failed attempt (coverage or spread off
    target) starts again from a fresh flat draw instead of re-crumpling the pile: re-crumpling a
    self-colliding pile pulls nodes out of it (explosions, nodes sunk into the table, strands far
    out). The T-shirt's higher lift lets the whole shirt hang before it is coiled down, so its
    first attempt usually lands on target."""

    lift_m: tuple[float, float] = (0.3, 0.45)
    radius_m: tuple[float, float] = (0.04, 0.09)
    restart_from_flat: bool = False

    def __post_init__(self):
        for n in ("lift_m", "radius_m"):
            lo, hi = getattr(self, n)
            if not 0 < lo <= hi:
                raise ConfigError(f"CrumpleConfig.{n} must be a range 0 < lo <= hi, got {(lo, hi)}")


@dataclass(frozen=True)
class TuckFallbackConfig:
    """The tuck tried after every regular tucked-sleeve attempt missed (coverage or sleeve under
    the body).

    Tucking both sleeves misses the coverage target, and a deep tuck whose side is lifted high and
    pulled inward leaves the body in a standing crease. So one sleeve: the side is lifted
    ``lift_m`` straight up, the cuff put ``into_body`` of the way from the body's side edge to its
    centre, and the side laid down ``lay_out`` of that distance outward, which keeps most of the
    body flat with part of the sleeve under it."""

    attempts: int = 4
    into_body: tuple[float, float] = (0.5, 0.65)
    lift_m: float = 0.14
    lay_out: float = 0.3

    def __post_init__(self):
        lo, hi = self.into_body
        if self.attempts < 0 or not 0 <= lo <= hi <= 1 or self.lift_m <= 0 or self.lay_out < 0:
            raise ConfigError("TuckFallbackConfig needs attempts >= 0, 0 <= into_body lo <= hi <= 1, "
                              f"lift_m > 0, lay_out >= 0; got {self}")


def sleeve_under_fraction(nodes_m: np.ndarray, flat_nodes_m: np.ndarray, spec: TShirtSpec, side: str,
                          radius_m: float = 0.02) -> float:
    """Fraction of one sleeve's nodes that lie under the body: a body node within ``radius_m`` in
    xy above it. Sleeve nodes are those more than 5 cm outside the flat body's side, body nodes
    those more than 3 cm inside it (the seams between stay out of both)."""
    if side not in ("left", "right"):
        raise UnknownName("sleeve side", side, ("left", "right"))
    nodes, flat = np.asarray(nodes_m, dtype=float), np.asarray(flat_nodes_m, dtype=float)
    if nodes.shape != flat.shape or nodes.ndim != 2 or nodes.shape[1] != 3:
        raise ConfigError(f"nodes {nodes.shape} and flat nodes {flat.shape} must be the same (N, 3) shape")
    half = spec.body_width_m / 2
    sign = -1.0 if side == "left" else 1.0
    body = np.flatnonzero(np.abs(flat[:, 0]) < half - 0.03)
    sleeve = np.flatnonzero(sign * flat[:, 0] > half + 0.05)
    if len(body) == 0 or len(sleeve) == 0:
        raise ConfigError("flat nodes do not look like this T-shirt spec (no body or no sleeve nodes)")
    d = np.linalg.norm(nodes[sleeve, None, :2] - nodes[None, body, :2], axis=2)
    near = np.argmin(d, axis=1)
    under = (d[np.arange(len(sleeve)), near] < radius_m) & (nodes[sleeve, 2] < nodes[body[near], 2])
    return float(under.mean())


@dataclass(frozen=True)
class StateConfig:
    crumpled_max_coverage: float = 0.3
    mild_min_coverage: float = 0.7
    mild_max_coverage: float = 0.95
    tucked_min_coverage: float = 0.75
    # Without self-collision, four attempts reach the coverage target on fewer than half the seeds.
    tucked_max_attempts: int = 10
    # A "tucked" sleeve with fewer of its nodes under the body has slid back out or lies beside it,
    # even when the coverage target passes.
    tucked_min_under_fraction: float = 0.2
    tucked_fallback: TuckFallbackConfig = TuckFallbackConfig()
    half_coverage: tuple[float, float] = (0.42, 0.58)
    half_flaps: int = 3
    half_flap_m: tuple[float, float] = (0.2, 0.35)  # how far each flap's edge point is folded in
    max_attempts: int = 4
    settle_max_s: float = 2.0
    # Crumpled cloth must stay within |x|, |y| <= this (the overhead view is +-0.47 m in y).
    max_spread_m: float = 0.45
    crumple_towel: CrumpleConfig = CrumpleConfig()
    crumple_tshirt: CrumpleConfig = CrumpleConfig(lift_m=(0.5, 0.65), restart_from_flat=True)
    # Generate each state in a new spawned process: the only way found to make the self-colliding
    # T-shirt's states bit-reproducible (see the module docstring). Costs < 1 s of start-up a state.
    fresh_process: bool = True

    def __post_init__(self):
        if self.max_attempts < 1 or self.tucked_max_attempts < 1 or self.settle_max_s <= 0:
            raise ConfigError("StateConfig.max_attempts and tucked_max_attempts must be >= 1 and settle_max_s > 0")
        lo, hi = self.half_coverage
        if not 0 < lo < hi <= 1 or self.half_flaps < 1 or not 0 < self.half_flap_m[0] <= self.half_flap_m[1]:
            raise ConfigError("StateConfig.half_coverage must be 0 < lo < hi <= 1, half_flaps >= 1, "
                              f"0 < half_flap_m[0] <= half_flap_m[1]; got {self.half_coverage}, "
                              f"{self.half_flaps}, {self.half_flap_m}")
        for kind in ("towel", "tshirt"):
            if not isinstance(getattr(self, f"crumple_{kind}"), CrumpleConfig):
                raise ConfigError(f"StateConfig.crumple_{kind} must be a CrumpleConfig")
        if not 0 <= self.tucked_min_under_fraction <= 1:
            raise ConfigError(f"StateConfig.tucked_min_under_fraction must be in [0, 1], got {self.tucked_min_under_fraction}")
        if not isinstance(self.tucked_fallback, TuckFallbackConfig):
            raise ConfigError("StateConfig.tucked_fallback must be a TuckFallbackConfig")


@dataclass(frozen=True)
class GeneratedState:
    name: str
    seed: int
    nodes_m: np.ndarray
    coverage: float
    from_cache: bool


_TSHIRT_ONLY = ("tucked_sleeve", "sleeve_over")


def states_for(kind: str) -> tuple[str, ...]:
    return STATES if kind == "tshirt" else tuple(s for s in STATES if s not in _TSHIRT_ONLY)


def _rotate_about_centre(nodes: np.ndarray, yaw_rad: float, shift_xy) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    out = nodes.copy()
    centre = nodes[:, :2].mean(axis=0)
    xy = nodes[:, :2] - centre
    out[:, 0] = centre[0] + c * xy[:, 0] - s * xy[:, 1] + shift_xy[0]
    out[:, 1] = centre[1] + s * xy[:, 0] + c * xy[:, 1] + shift_xy[1]
    return out


class StateGenerator:
    """Makes the named states in a ``PybulletWorld`` with proxy grippers (no arm motion)."""

    def __init__(self, config: StateConfig = StateConfig()):
        self.config = config

    def generate(self, world, name: str, seed: int) -> tuple[np.ndarray, float]:
        valid = states_for(world.garment.kind)
        if name not in valid:
            raise UnknownName(f"initial state for a {world.garment.kind}", name, valid)
        if world.busy or any(world.is_holding(a) for a in ("left", "right")):
            raise SimError("cannot generate a cloth state while the world is busy or holding cloth")
        rng = np.random.default_rng([_RNG_STREAM, STATES.index(name), int(seed)])
        getattr(self, f"_{name}")(world, rng)
        return world.cloth_nodes_m(), world.mesh_coverage()

    def generate_fresh(self, world, name: str, seed: int) -> tuple[np.ndarray, float]:
        """Generate in a new world built like ``world`` (in a new process unless
        ``config.fresh_process`` is off), so the result depends on (config, name, seed) only."""
        valid = states_for(world.garment.kind)
        if name not in valid:
            raise UnknownName(f"initial state for a {world.garment.kind}", name, valid)
        from sim.state_process import generate_in_new_process, generate_in_new_world

        job = (replace(world.config, gui=False), world.dual_arm.config, self.config, name, int(seed))
        if not self.config.fresh_process:
            return generate_in_new_world(*job)
        return generate_in_new_process(job)

    def _settle(self, world) -> None:
        world.settle(self.config.settle_max_s)

    def _flat(self, world, rng) -> None:
        yaw = rng.uniform(-0.17, 0.17)
        world.set_cloth_state(_rotate_about_centre(world.flat_nodes_m(), yaw, rng.uniform(-0.02, 0.02, 2)))
        self._settle(world)

    def _crumpled(self, world, rng) -> None:
        how = getattr(self.config, f"crumple_{world.garment.kind}")
        self._flat(world, rng)
        px = ProxyGripper(world)
        try:
            for attempt in range(self.config.max_attempts):
                if attempt and how.restart_from_flat:
                    self._flat(world, rng)
                nodes = world.cloth_nodes_m()
                if attempt == 0 or how.restart_from_flat:
                    node = int(rng.integers(len(nodes)))
                else:
                    # Re-crumple from the top of the pile: pulling a buried node up through the
                    # layers above it made self-colliding cloth explode.
                    top = np.argsort(nodes[:, 2])[-max(3, len(nodes) // 10):]
                    node = int(rng.choice(top))
                px.grab_node(node)
                centre = rng.uniform(-0.06, 0.06, 2)
                lift = rng.uniform(*how.lift_m)
                move_together(world, [(px, [centre[0], centre[1], lift])], 0.8)
                radius, phase = rng.uniform(*how.radius_m), rng.uniform(0, 2 * math.pi)
                # Lowering while circling lays the hanging cloth down in a pile, not a sheet.
                for k in range(1, 9):
                    a = phase + k * math.pi / 3
                    z = lift + (0.04 - lift) * k / 8
                    move_together(world, [(px, [centre[0] + radius * math.cos(a),
                                                centre[1] + radius * math.sin(a), z])], 0.15)
                px.release()
                self._settle(world)
                spread = float(np.abs(world.cloth_nodes_m()[:, :2]).max())
                # A strand dragged out of the camera's view and the arms' reach is re-crumpled too.
                if (world.mesh_coverage() <= self.config.crumpled_max_coverage
                        and spread <= self.config.max_spread_m):
                    break
        finally:
            px.remove()

    def _fold_flap(self, world, rng, dist_m: tuple[float, float]) -> None:
        """Fold a random edge point inward (toward the cloth's centre) by a distance in dist_m."""
        edge = boundary_nodes(world.garment.triangles)
        nodes = world.cloth_nodes_m()
        node = int(rng.choice(edge))
        centre = nodes[:, :2].mean(axis=0)
        inward = centre - nodes[node, :2]
        inward /= max(np.linalg.norm(inward), 1e-9)
        target = nodes[node, :2] + inward * rng.uniform(*dist_m) + rng.normal(0, 0.02, 2)
        px = ProxyGripper(world)
        try:
            px.grab_node(node)
            mid = (nodes[node, :2] + target) / 2
            move_together(world, [(px, [mid[0], mid[1], 0.08])], 0.4)
            move_together(world, [(px, [target[0], target[1], 0.02])], 0.4)
            px.release()
        finally:
            px.remove()
        self._settle(world)

    def _mild(self, world, rng) -> None:
        for _ in range(self.config.max_attempts):
            self._flat(world, rng)
            self._fold_flap(world, rng, (0.06, 0.16))
            cov = world.mesh_coverage()
            if self.config.mild_min_coverage <= cov <= self.config.mild_max_coverage:
                return

    def _half(self, world, rng) -> None:
        lo, hi = self.config.half_coverage
        for _ in range(self.config.max_attempts):
            self._flat(world, rng)
            for _ in range(self.config.half_flaps):
                self._fold_flap(world, rng, self.config.half_flap_m)
                if world.mesh_coverage() <= hi:
                    break
            if lo <= world.mesh_coverage() <= hi:
                return

    def _tucked_sleeve(self, world, rng) -> None:
        if not isinstance(world.garment.spec, TShirtSpec):
            raise UnknownName("initial state for a towel", "tucked_sleeve", states_for("towel"))
        best = None  # (coverage, nodes) of the best attempt with a sleeve under the body
        for _ in range(self.config.tucked_max_attempts):
            self._flat(world, rng)
            sides = ["left", "right"]
            both = rng.random() < 0.4
            chosen = sides if both else [sides[int(rng.integers(2))]]
            for side in chosen:
                self._tuck(world, rng, side, deep=not both)
            if self._keep_tucked(world, chosen):
                return
            best = self._better(world, chosen, best)
        # Drawn only after every regular attempt missed, so a seed they pass keeps its state.
        fb = self.config.tucked_fallback
        for _ in range(fb.attempts):
            self._flat(world, rng)
            side = ("left", "right")[int(rng.integers(2))]
            self._tuck_into_body(world, rng, side, fb)
            if self._keep_tucked(world, [side]):
                return
            best = self._better(world, [side], best)
        # Nothing reached the target: keep the tucked attempt closest to it, not merely the last.
        if best is not None:
            world.set_cloth_state(best[1])
            self._settle(world)

    def _keep_tucked(self, world, sides) -> bool:
        """Settle; True if this attempt is a tucked sleeve on coverage target."""
        self._settle(world)
        return self._tucked(world, sides) and world.mesh_coverage() >= self.config.tucked_min_coverage

    def _tucked(self, world, sides) -> bool:
        nodes, flat = world.cloth_nodes_m(), world.flat_nodes_m()
        return max(sleeve_under_fraction(nodes, flat, world.garment.spec, s) for s in sides) \
            >= self.config.tucked_min_under_fraction

    def _better(self, world, sides, best):
        cov = world.mesh_coverage()
        if self._tucked(world, sides) and (best is None or cov > best[0]):
            return cov, world.cloth_nodes_m()
        return best

    def _sleeve_over(self, world, rng) -> None:
        """A flat shirt with one sleeve folded over its body: the cuff carried low from where it
        lies to 0.6-0.85 of the way to the body's centre (what a fling leaves when a sleeve is
        thrown across the body)."""
        self._flat(world, rng)
        side = ("left", "right")[int(rng.integers(2))]
        nodes, cuff, body_centre, _, _ = self._side(world, side)
        shoulder = nodes[world.garment.keypoints[f"{side}_shoulder"]]
        target = shoulder + (body_centre - shoulder) * rng.uniform(0.6, 0.85)
        px = ProxyGripper(world)
        try:
            px.grab_node(cuff)
            mid = (nodes[cuff] + target) / 2
            move_together(world, [(px, [mid[0], mid[1], 0.10])], 0.5)
            move_together(world, [(px, [target[0], target[1], 0.02])], 0.5)
            px.release()
        finally:
            px.remove()
        self._settle(world)

    @staticmethod
    def _side(world, side: str):
        """(nodes, cuff node, body centre, middle of the body's side, node to lift there)."""
        kp = world.garment.keypoints
        nodes = world.cloth_nodes_m()
        cuff, waist, shoulder = kp[f"{side}_sleeve"], kp[f"{side}_waist"], kp[f"{side}_shoulder"]
        body_centre = (nodes[kp["left_waist"]] + nodes[kp["right_shoulder"]]) / 2
        # Lift the body's side between waist and shoulder so the sleeve can slide beneath it.
        side_mid = (nodes[waist] + nodes[shoulder]) / 2
        lift_node = int(np.argmin(np.linalg.norm(nodes - side_mid, axis=1)))
        return nodes, cuff, body_centre, side_mid, lift_node

    def _tuck(self, world, rng, side: str, deep: bool) -> None:
        nodes, cuff, body_centre, _, lift_node = self._side(world, side)
        frac = rng.uniform(0.45, 0.7) if deep else rng.uniform(0.2, 0.35)
        target = nodes[cuff] + (body_centre - nodes[cuff]) * frac
        lifted = nodes[lift_node] + (body_centre - nodes[lift_node]) * 0.25 + [0, 0, 0.18]
        back = nodes[lift_node] + [0, 0, 0.02]
        self._tuck_motion(world, nodes, lift_node, lifted, cuff, target, back)

    def _tuck_into_body(self, world, rng, side: str, fb: TuckFallbackConfig) -> None:
        """The fallback tuck: the cuff goes inside the body's outline; the side is lifted straight
        up (pulling it inward creased the body) and laid down slightly outward."""
        nodes, cuff, body_centre, side_mid, lift_node = self._side(world, side)
        target = side_mid + (body_centre - side_mid) * rng.uniform(*fb.into_body)
        lifted = nodes[lift_node] + [0, 0, fb.lift_m]
        back = nodes[lift_node] - (body_centre - nodes[lift_node]) * fb.lay_out + [0, 0, 0.02]
        self._tuck_motion(world, nodes, lift_node, lifted, cuff, target, back)

    def _tuck_motion(self, world, nodes, lift_node: int, lifted, cuff: int, target, back) -> None:
        body, sleeve = ProxyGripper(world, radius_m=0.03), ProxyGripper(world)
        try:
            body.grab_node(lift_node)
            move_together(world, [(body, lifted)], 0.5)
            sleeve.grab_node(cuff)
            move_together(world, [(sleeve, nodes[cuff] + [0, 0, 0.03])], 0.2)
            move_together(world, [(sleeve, [target[0], target[1], 0.015])], 0.6)
            sleeve.release()
            world.step_physics(round(0.2 / world.physics_dt_s))
            move_together(world, [(body, back)], 0.5)
            body.release()
        finally:
            body.remove()
            sleeve.remove()


class StateCache:
    """Node arrays on disk (``.npy`` + ``.json``), keyed so a changed garment or material misses."""

    def __init__(self, root: Path | str | None = None):
        self.root = Path(root) if root is not None else default_cache_dir()

    def key(self, world, name: str, seed: int) -> str:
        cfg = world.config
        fields = {"garment": asdict(cfg.garment), "cloth": asdict(cfg.cloth_params),
                  "hz": cfg.physics_rate_hz, "v": _GENERATOR_VERSION[world.garment.kind]}
        state_v = _STATE_VERSION.get((world.garment.kind, name))
        if state_v is not None:  # only then, so the other states keep their keys
            fields["state_v"] = state_v
        ident = json.dumps(fields, sort_keys=True, default=str)
        digest = hashlib.sha1(ident.encode()).hexdigest()[:12]
        return f"{world.garment.kind}_{digest}_{name}_{int(seed)}"

    def load(self, world, name: str, seed: int) -> tuple[np.ndarray, float] | None:
        base = self.root / self.key(world, name, seed)
        try:
            nodes = np.load(base.with_suffix(".npy"))
            meta = json.loads(base.with_suffix(".json").read_text())
        except (OSError, ValueError):
            return None
        if nodes.shape != (world.garment.n_nodes, 3) or not np.all(np.isfinite(nodes)):
            return None
        return nodes, float(meta["coverage"])

    def save(self, world, name: str, seed: int, nodes: np.ndarray, coverage: float) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        base = self.root / self.key(world, name, seed)
        # Write-then-rename so a reader in another process never sees half a file.
        tmp = base.with_name(base.name + f".tmp{os.getpid()}")
        np.save(tmp.with_suffix(".npy"), nodes)
        tmp.with_suffix(".json").write_text(json.dumps({"coverage": coverage, "state": name, "seed": int(seed)}))
        os.replace(tmp.with_suffix(".npy"), base.with_suffix(".npy"))
        os.replace(tmp.with_suffix(".json"), base.with_suffix(".json"))


class InitialStates:
    """Puts a world into a named, seeded state, from the cache when possible."""

    def __init__(self, cache: StateCache | None = None, generator: StateGenerator | None = None):
        self.cache = cache if cache is not None else StateCache()
        self.generator = generator or StateGenerator()

    def apply(self, world, name: str, seed: int) -> GeneratedState:
        valid = states_for(world.garment.kind)
        if name not in valid:
            raise UnknownName(f"initial state for a {world.garment.kind}", name, valid)
        hit = self.cache.load(world, name, seed)
        if hit is not None:
            nodes, cov = hit
            world.set_cloth_state(nodes)
            world.settle(0.5)
            return GeneratedState(name, int(seed), world.cloth_nodes_m(), cov, True)
        nodes, cov = self.generator.generate_fresh(world, name, seed)
        self.cache.save(world, name, seed, nodes, cov)
        world.set_cloth_state(nodes)
        world.settle(0.5)
        return GeneratedState(name, int(seed), world.cloth_nodes_m(), cov, False)
