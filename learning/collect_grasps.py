"""``python -m learning.collect_grasps --workers N --samples K --out DIR``: self-supervised grasp
data from the pybullet dry-run.

Each episode builds the executive's sim cell (``executive.cell.build_sim_cell``) for one garment in
a seeded crumpled/mild state and takes ``--steps`` actions. Per action: observe (the executive's
masker and Eq. 1 coverage), draw a primitive uniformly, build that primitive's rotated/scaled
views, pick a valid view pixel at random (probability epsilon, or always without ``--weights``)
or by the value net's argmax, decode it to (C, theta, omega, phi), turn it into skill parameters
with ``trees.grasps.to_skill_params`` and run the skill leaf in a one-leaf tree until it ends.
Reward = Δcoverage / flat coverage. Refused plans (the backend clock did not move) are stored with
reward 0 and ``executed=False``: the net must learn that such pixels are worth nothing.

One worker process per core (``--workers``); worker w takes episodes w, w + N, w + 2N, ... and
writes its own replay file, so a restarted collection skips the episodes already on disk.
It builds the executive's cell and the trees' skill leaves, so it lives in ``learning``, above the
layers it drives; perception only reads the replay files it writes.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinematics.errors import ConfigError, FabricFoldError
from perception.grasping.action_maps import (ActionMapConfig, ViewIndex, decode, graspable, make_views,
                                             valid_in_image)
from perception.grasping.base import PRIMITIVES, GraspAction
from perception.grasping.replay import GraspSample, ReplayWriter, done_episodes, view_to_uint8

FABRICS = ("towel", "tshirt")
SEED_OFFSET = 1000  # episode k runs seed 1000 + k: clear of the benchmarks' seeds 0-999


@dataclass(frozen=True)
class Observation:
    frame: object  # RGBDFrame
    mask: np.ndarray
    coverage: float


@dataclass(frozen=True)
class ActionOutcome:
    executed: bool  # the backend clock advanced: the skill moved the arms
    success: bool
    reason: str
    coverage_before: float
    coverage_after: float
    duration_s: float  # backend seconds

    @property
    def reward(self) -> float:
        return self.coverage_after - self.coverage_before


class DryRunActor:
    """Runs single actions in a sim cell: observe, execute one skill leaf, observe again."""

    def __init__(self, cell, kit, settle_s: float = 1.5, max_ticks: int = 20000, params_config=None):
        """``params_config``: a ``trees.grasps.CandidateParamsConfig`` (None: the skills' own
        settings, as collection uses; the policy comparison passes the unfold tree's)."""
        from trees.deps import default_skill_leaves

        self.cell, self.kit = cell, kit
        self.params_config = params_config
        self.leaves = default_skill_leaves()
        self.settle_s = settle_s
        self.max_ticks = max_ticks
        self._n = 0

    def observe(self) -> Observation:
        frame = self.cell.backend.capture("overhead")
        mask = np.asarray(self.kit.masker.mask(frame), dtype=bool)
        return Observation(frame, mask, float(self.cell.setup_kwargs["coverage"].coverage(mask)))

    def execute(self, action: GraspAction, obs: Observation) -> tuple[ActionOutcome, Observation]:
        import py_trees
        from py_trees.common import Access, Status

        from skills.params import OBS_FRAME_KEY, OBS_MASK_KEY, SKILL_RESULT_KEY
        from trees.grasps import to_skill_params

        self._n += 1
        key = f"/collect/params_{self._n}"
        bb = py_trees.blackboard.Client(name=f"collect_writer_{self._n}")
        for k in (OBS_FRAME_KEY, OBS_MASK_KEY, key, SKILL_RESULT_KEY):
            bb.register_key(k, access=Access.WRITE)
        bb.set(OBS_FRAME_KEY, obs.frame)
        bb.set(OBS_MASK_KEY, obs.mask)
        bb.set(key, to_skill_params(action, self.params_config))
        if bb.exists(SKILL_RESULT_KEY):
            bb.unset(SKILL_RESULT_KEY)
        leaf = self.leaves.for_primitive(action.primitive)(f"collect_{action.primitive}_{self._n}", key)
        tree = py_trees.trees.BehaviourTree(leaf)
        tree.setup(**self.cell.setup_kwargs)
        backend = self.cell.backend
        t0 = backend.time_s()
        for _ in range(self.max_ticks):
            tree.tick()
            if leaf.status != Status.RUNNING:
                break
        else:
            tree.interrupt()
        result = bb.get(SKILL_RESULT_KEY) if bb.exists(SKILL_RESULT_KEY) else None
        executed = backend.time_s() > t0
        tree.shutdown()
        if executed and not (result and result.success):
            self._return_home()
        if executed and hasattr(backend, "settle"):
            backend.settle(self.settle_s)
        after = self.observe_or_none()
        cov_after = after.coverage if after is not None else 0.0
        outcome = ActionOutcome(executed, bool(result and result.success),
                                "" if result is None else result.reason, obs.coverage, cov_after,
                                backend.time_s() - t0)
        return outcome, after

    def _return_home(self) -> None:
        """A failed skill stops the arms where they are, often over the cloth, where they would hide
        it from the camera and corrupt the next coverage. A successful skill ends with a retreat
        home; after a failure the dry-run teleports the arms home (simulator only: a real cell
        would plan that move)."""
        backend = self.cell.backend
        if not hasattr(backend, "set_joint_positions_rad"):
            return
        from skills.backend import ARMS

        backend.stop()
        for arm in ARMS:
            backend.open_gripper(arm)
        while backend.busy:
            backend.step()
        backend.set_joint_positions_rad(self.cell.setup_kwargs["dual_arm"].q_home_rad)

    def observe_or_none(self) -> Observation | None:
        try:
            return self.observe()
        except FabricFoldError:
            return None  # the cloth left the view (or fell off the table): no next observation


def random_index(valid: np.ndarray, n_scales: int, rng: np.random.Generator) -> ViewIndex | None:
    flat = np.flatnonzero(valid)
    if len(flat) == 0:
        return None
    n, rem = divmod(int(rng.choice(flat)), valid.shape[1] * valid.shape[2])
    y, x = divmod(rem, valid.shape[2])
    return ViewIndex(n // n_scales, n % n_scales, x, y)


@dataclass(frozen=True)
class CollectConfig:
    out: Path
    workers: int = 2
    samples: int = 400
    steps: int = 6
    epsilon: float = 0.5  # with --weights: probability of a random action
    weights: Path | None = None
    time_limit_s: float = 3600.0
    inits: tuple[str, ...] = ("crumpled", "mild")

    def __post_init__(self):
        if not self.inits:
            raise ConfigError("--inits needs at least one initial state")
        if self.workers < 1 or self.samples < 1 or self.steps < 1:
            raise ConfigError("--workers, --samples and --steps must be >= 1")
        if not 0.0 <= self.epsilon <= 1.0:
            raise ConfigError(f"--epsilon must be in [0, 1], got {self.epsilon}")
        if self.time_limit_s <= 0:
            raise ConfigError("--time-limit-s must be positive")


def _choose(views, obs, cfg_maps, scorer, epsilon, rng):
    """(ViewIndex, action, source) or None when no view pixel is valid."""
    grasp_mask = graspable(obs.mask, cfg_maps)
    if scorer is not None and rng.random() >= epsilon:
        values = scorer(views)
        scored = np.where(views.valid, values, -np.inf).reshape(-1)
        for flat in np.argsort(-scored)[: int(views.valid.sum())][:200]:
            n, rem = divmod(int(flat), views.valid.shape[1] * views.valid.shape[2])
            y, x = divmod(rem, views.valid.shape[2])
            idx = views.index_of(n, x, y)
            act = decode(views, idx, cfg_maps, scored[flat])
            if valid_in_image(act, grasp_mask, None):
                return idx, act, "greedy"
    for _ in range(50):
        idx = random_index(views.valid, len(views.scales), rng)
        if idx is None:
            return None
        act = decode(views, idx, cfg_maps)
        if valid_in_image(act, grasp_mask, None):
            return idx, act, "random"
    return None


def _scorer_from(weights: Path | None):
    if weights is None:
        return None, ActionMapConfig()
    import torch

    from perception.grasping.value_net import load_value_net

    ckpt = load_value_net(weights)

    def score(views):
        with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
            return ckpt.net(torch.from_numpy(views.images), views.primitive).float().numpy()

    return score, ckpt.action_maps


def run_episode(episode: int, cfg: CollectConfig, writer: ReplayWriter, scorer, maps: ActionMapConfig,
                log) -> int:
    from executive.cell import CellRequest, build_sim_cell
    from trees.deps import default_perception

    rng = np.random.default_rng(episode)
    fabric = FABRICS[episode % len(FABRICS)]
    init = cfg.inits[(episode // len(FABRICS)) % len(cfg.inits)]
    seed = SEED_OFFSET + episode
    kit = default_perception()
    cell = build_sim_cell(CellRequest(fabric, init, seed), kit)
    written = 0
    try:
        actor = DryRunActor(cell, kit)
        obs = actor.observe_or_none()
        for step in range(cfg.steps):
            if obs is None:
                break
            primitive = PRIMITIVES[int(rng.integers(len(PRIMITIVES)))]
            views = make_views(obs.frame.rgb, obs.mask, primitive, maps)
            chosen = _choose(views, obs, maps, scorer, cfg.epsilon, rng)
            if chosen is None:
                continue
            idx, action, source = chosen
            t0 = time.perf_counter()
            outcome, nxt = actor.execute(action, obs)
            reward = outcome.reward if outcome.executed else 0.0
            writer.append(GraspSample(
                episode=episode, step=step, fabric=fabric, seed=seed, primitive=primitive, rotation=idx.rotation,
                scale=idx.scale, x_px=idx.x_px, y_px=idx.y_px,
                view=view_to_uint8(views.images[views.flat_index(idx)]), reward=float(reward),
                coverage_before=outcome.coverage_before, coverage_after=outcome.coverage_after,
                executed=outcome.executed, skill_success=outcome.success, source=source,
                center_px=action.center_px, angle_rad=action.angle_rad, width_px=float(action.width_px),
                reason=outcome.reason[:200]))
            written += 1
            print(f"episode {episode} step {step} {fabric} {primitive:10s} {source:6s} "
                  f"cov {outcome.coverage_before:.3f} -> {outcome.coverage_after:.3f} "
                  f"{'ok' if outcome.success else 'FAIL ' + outcome.reason[:60]} ({time.perf_counter() - t0:.1f} s)",
                  file=log, flush=True)
            obs = nxt if outcome.executed else obs
    finally:
        cell.close()
    return written


def worker(w: int, cfg: CollectConfig, deadline: float) -> int:
    """One collector process: its share of episodes until its share of samples or the deadline."""
    import torch

    torch.set_num_threads(1)
    writer = ReplayWriter(cfg.out, f"worker-{w}")
    done = done_episodes(cfg.out)
    from perception.grasping.replay import load_replay

    mine = sum(1 for s in load_replay(cfg.out).samples if s.episode % cfg.workers == w)
    target = math.ceil(cfg.samples / cfg.workers)
    scorer, maps = _scorer_from(cfg.weights)
    log = (Path(cfg.out) / f"worker-{w}.log").open("a", encoding="utf-8")
    episode = w
    try:
        while mine < target and time.time() < deadline:
            if episode not in done:
                try:
                    mine += run_episode(episode, cfg, writer, scorer, maps, log)
                except FabricFoldError as e:
                    print(f"episode {episode} failed: {e}", file=log, flush=True)
            episode += cfg.workers
    finally:
        log.close()
    return mine


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m learning.collect_grasps", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--workers", type=int, default=2, help="worker processes (one per core)")
    p.add_argument("--samples", type=int, default=400, help="total samples to reach (resumed runs count what exists)")
    p.add_argument("--out", type=Path, required=True, help="replay folder")
    p.add_argument("--steps", type=int, default=6, help="actions per episode")
    p.add_argument("--weights", type=Path, default=None, help="value net for epsilon-greedy actions (default: random)")
    p.add_argument("--epsilon", type=float, default=0.5, help="random-action probability with --weights")
    p.add_argument("--time-limit-s", type=float, default=3600.0, help="stop starting episodes after this")
    p.add_argument("--inits", nargs="+", choices=("crumpled", "mild", "tucked_sleeve", "flat"),
                   default=["crumpled", "mild"], help="initial states, cycled over episodes")
    return p


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    try:
        cfg = CollectConfig(a.out, a.workers, a.samples, a.steps, a.epsilon, a.weights, a.time_limit_s,
                            tuple(a.inits))
        if cfg.weights is not None:
            _scorer_from(cfg.weights)  # fail now, not in every worker
    except FabricFoldError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    cfg.out.mkdir(parents=True, exist_ok=True)
    deadline = time.time() + cfg.time_limit_s
    t0 = time.perf_counter()
    if cfg.workers == 1:
        counts = [worker(0, cfg, deadline)]
    else:
        with ProcessPoolExecutor(cfg.workers) as pool:
            counts = list(pool.map(worker, range(cfg.workers), [cfg] * cfg.workers, [deadline] * cfg.workers))
    print(f"collected: {sum(counts)} samples in {cfg.out} ({counts} per worker, {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
