"""Skill-level figures in the pybullet dry-run: ``python -m benchmarks.skills [--seeds N] [--only NAME]``.

Per claim of issue #4: pick & place accuracy, fling coverage (towel corners, T-shirt shoulders),
pick & drag vs pick & place on the tucked-sleeve shirt, fold mirror error, fling tracking error,
and the planning time of each primitive (no execution). Grasp pixels come from the simulator's
ground truth (keypoint nodes projected into the overhead image): this measures the skills, not a
grasp policy. The trial functions are shared with ``tests/skills/test_skills_pybullet.py``.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np
import py_trees
from py_trees.common import Status

from kinematics.dls import DlsIK
from kinematics.trajectory import TrajectoryPlanner
from sim.garments import TowelSpec, TShirtSpec
from sim.states import InitialStates
from sim.world import PybulletWorld, WorldConfig
from skills.config import PickDragConfig
from skills.errors import FailureCategory
from skills.params import OBS_FRAME_KEY, OBS_MASK_KEY, SKILL_RESULT_KEY, LineGraspParams


def make_clearance(dual_arm):
    try:
        from kinematics.clearance import ClearanceChecker
    except ImportError:  # the clearance module has not landed: refuse nothing, and say so
        print("WARNING: kinematics.clearance missing; trajectories are not clearance-checked")

        class _NoCheck:
            def check(self, traj):
                return True
        return _NoCheck()
    return ClearanceChecker(dual_arm)


@dataclass
class Rig:
    """A world and the dependencies a skill leaf's setup takes."""

    world: PybulletWorld
    deps: dict

    def close(self):
        self.world.close()


def make_rig(garment: str = "towel") -> Rig:
    spec = TowelSpec() if garment == "towel" else TShirtSpec()
    world = PybulletWorld(WorldConfig(garment=spec))
    da = world.dual_arm
    # Kinova's "home" puts both tools 5 cm apart over the table centre; "retract" is clear of the
    # cloth and of the overhead camera's view, so skills start (and end) there.
    world.set_joint_positions_rad(da.q_retract_rad)
    ik = DlsIK(da)
    deps = dict(backend=world, ik=ik, planner=TrajectoryPlanner(da, ik=ik), dual_arm=da,
                clearance=make_clearance(da))
    return Rig(world, deps)


def observe(world) -> tuple:
    """Overhead frame and the simulator's cloth mask (segmentation: ground truth for skill tests)."""
    frame = world.capture("overhead")
    mask = frame.segmentation == world.cloth_body_id
    bb = py_trees.blackboard.Blackboard
    bb.set(OBS_FRAME_KEY, frame)
    bb.set(OBS_MASK_KEY, mask)
    return frame, mask


def run_leaf(leaf, rig: Rig, max_sim_s: float = 60.0):
    """Tick ``leaf`` until it leaves RUNNING; returns (status, SkillResult, wall seconds)."""
    leaf.setup(**rig.deps)
    t0, w0 = rig.world.time_s(), time.perf_counter()
    while True:
        leaf.tick_once()
        if leaf.status != Status.RUNNING:
            break
        if rig.world.time_s() - t0 > max_sim_s:
            leaf.stop(Status.INVALID)
            raise RuntimeError(f"{leaf.name} still running after {max_sim_s} s simulated")
    return leaf.status, py_trees.blackboard.Blackboard.get(SKILL_RESULT_KEY), time.perf_counter() - w0


def pixel_of(world, point_m) -> tuple[float, float]:
    return tuple(float(v) for v in world.camera("overhead").project(np.asarray(point_m)[None])[0])


def line_params(world, a_m, b_m) -> LineGraspParams:
    pa, pb = np.array(pixel_of(world, a_m)), np.array(pixel_of(world, b_m))
    d = pb - pa
    return LineGraspParams(tuple((pa + pb) / 2), float(np.arctan2(d[1], d[0])), float(np.linalg.norm(d)))


def _valid_line_grasp(world, a_m, b_m, reach_m: float = 0.70, min_gap_m: float = 0.15) -> bool:
    """The peers' validity mask for two-arm grasps: each point inside its own arm's reach disk
    (left arm the point nearer its base) and the two far enough apart for the grippers."""
    from skills.geometry import assign_arms
    bases = {arm: world.dual_arm.base_pose(arm).position_m for arm in ("left", "right")}
    pts = np.array([a_m, b_m], dtype=float)
    which = assign_arms(pts, bases)
    in_reach = all(np.linalg.norm(pts[i, :2] - bases[arm][:2]) <= reach_m for arm, i in which.items())
    return in_reach and np.linalg.norm(pts[0, :2] - pts[1, :2]) >= min_gap_m


# A hidden corner is grasped at the uncovered node nearest to it on the flat towel when that node is
# at most this far from it (one mesh ring is 2.5 cm); farther, the pinch lands on another part of
# the towel.
CORNER_GRASP_OFFSET_M = 0.03


def visible_nodes(world, frame=None, tol_m: float = 0.01) -> np.ndarray:
    """(N,) bool: the cloth nodes the overhead camera sees (no other layer above them)."""
    cam = world.camera("overhead")
    frame = frame if frame is not None else world.capture("overhead")
    nodes = world.cloth_nodes_m()
    uv = np.rint(cam.project(nodes)).astype(int)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < cam.width_px) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height_px)
    seen = np.zeros(len(nodes), bool)
    seen[inside] = np.abs(frame.depth_m[uv[inside, 1], uv[inside, 0]] - cam.depth_of(nodes[inside])) < tol_m
    return seen


def corner_grasp_points(world, frame=None) -> dict[str, tuple[np.ndarray, float]]:
    """Per towel corner: (where to grasp it (m), how far that is from the corner on the flat towel (m)).

    An uncovered corner is grasped where it is. A corner under another layer cannot be pinched
    from above: its pixel shows the layer on top, and the gripper anchors that layer instead, so
    the lifted towel hangs folded. When an uncovered node lies within ``CORNER_GRASP_OFFSET_M`` of it on the flat
    towel (the corner turned just under), that node is grasped instead; farther, no uncovered
    point is the corner, and the corner's own position stays the grasp (the second number says how
    far the nearest uncovered node was).
    """
    seen = visible_nodes(world, frame)
    nodes, flat = world.cloth_nodes_m(), world.flat_nodes_m()
    out = {}
    for name in ("corner1", "corner2", "corner3", "corner4"):
        i = world.garment.keypoints[name]
        if seen[i] or not seen.any():
            out[name] = (nodes[i], 0.0)
            continue
        d = np.where(seen, np.linalg.norm(flat[:, :2] - flat[i, :2], axis=1), np.inf)
        j = int(np.argmin(d))
        out[name] = (nodes[j] if d[j] <= CORNER_GRASP_OFFSET_M else nodes[i], float(d[j]))
    return out


def adjacent_corner_pair(world, prefer_long_edge: bool = False, grasps=None,
                         near_m: float = CORNER_GRASP_OFFSET_M) -> tuple[str, str]:
    """The first of ``ranked_corner_pairs``."""
    return ranked_corner_pairs(world, prefer_long_edge, grasps, near_m)[0]


def ranked_corner_pairs(world, prefer_long_edge: bool = False, grasps=None,
                        near_m: float = CORNER_GRASP_OFFSET_M) -> list[tuple[str, str]]:
    """The adjacent towel corner pairs, best to grasp first: a valid two-arm grasp if any pair is,
    both graspable near the corner if possible (an uncovered node within ``near_m`` of it on the
    flat towel; ``grasps`` from ``corner_grasp_points``; ``near_m = 0``: only a corner that is
    itself uncovered), then (with
    ``prefer_long_edge``) the pair on one of the towel's long edges, then the pair farthest apart.

    Held by a short edge the towel hangs its long way down, and the hanging sim cloth narrows
    toward its free edge, so its far corners start the swing much closer together than when it is
    held by a long edge.
    """
    grasps = grasps or corner_grasp_points(world)
    names = ("corner1", "corner2", "corner3", "corner4")
    flat, index = world.garment.vertices_m, world.garment.keypoints

    def near(n) -> int:
        return int(grasps[n][1] <= near_m)

    def rest_length_m(p) -> float:
        return round(float(np.linalg.norm(flat[index[p[0]]] - flat[index[p[1]]])), 3) if prefer_long_edge else 0.0
    pairs = [(names[i], names[(i + 1) % 4]) for i in range(4)]
    return sorted(pairs, reverse=True, key=lambda p: (_valid_line_grasp(world, grasps[p[0]][0], grasps[p[1]][0]),
                                                      near(p[0]) + near(p[1]), rest_length_m(p),
                                                      np.linalg.norm(grasps[p[0]][0] - grasps[p[1]][0])))


@dataclass(frozen=True)
class FlingTrial:
    seed: int
    coverage_before: float
    coverage_after: float
    status: str
    reason: str
    max_tracking_error_m: float
    stretch_width_m: float
    stretch_reason: str
    wall_s: float
    # Farthest held node from the grasped keypoints, measured on the flat mesh: a few cm is the
    # keypoint's own patch; more means the gripper also anchored another layer of the pile.
    grasp_spread_m: float = float("nan")
    reached_swing: bool = False  # the arms started the swing (the plan and the pickup held)
    # Fastest tool (m/s, over one control period) while both grippers held cloth, and at the release.
    peak_tool_speed_m_s: float = float("nan")
    release_tool_speed_m_s: float = float("nan")
    pair: tuple[str, str] = ("", "")  # the grasped keypoints


def _note_held_nodes(world) -> dict:
    """Record the nodes each gripper anchors (the world forgets them at release)."""
    held: dict = {}
    close = world.close_gripper

    def close_and_note(arm):
        report = close(arm)
        held[arm] = world.held_nodes(arm)
        return report
    world.close_gripper = close_and_note
    return held


def _note_tool_speeds(world) -> dict:
    """Record the fastest tool speed while both grippers hold cloth, and the speed when the first
    holding gripper opens."""
    noted = {"peak": 0.0, "release": float("nan")}
    step, open_gripper = world.step, world.open_gripper
    prev, last_speed = [None], [0.0]

    def tools():
        return np.array([world.tool_position_m(arm) for arm in ("left", "right")])

    def step_and_note():
        busy = step()
        now = tools()
        if prev[0] is not None:
            last_speed[0] = float(np.linalg.norm(now - prev[0], axis=1).max()) / world.control_period_s
            if world.is_holding("left") and world.is_holding("right"):
                noted["peak"] = max(noted["peak"], last_speed[0])
        prev[0] = now
        return busy

    def open_and_note(arm):
        if world.is_holding(arm) and np.isnan(noted["release"]):
            noted["release"] = last_speed[0]
        open_gripper(arm)
    world.step, world.open_gripper = step_and_note, open_and_note
    return noted


def grasp_spread_m(world, held: dict, keypoints) -> float:
    flat = world.garment.vertices_m[:, :2]
    targets = flat[[world.garment.keypoints[k] for k in keypoints]]
    nodes = [n for arm_nodes in held.values() for n in arm_nodes]
    if not nodes:
        return float("nan")
    d = np.linalg.norm(flat[nodes][:, None, :] - targets[None, :, :], axis=2).min(axis=1)
    return float(d.max())


TSHIRT_FLING_PAIRS = {"shoulders": ("left_shoulder", "right_shoulder"), "waist": ("left_waist", "right_waist")}


def fling_trial(garment: str, seed: int, rig: Rig | None = None, config=None,
                prefer_long_edge: bool = False, exact_corners: bool = False,
                tshirt_pair: str = "shoulders") -> FlingTrial:
    """One fling from the crumpled state ``seed``: towel by two adjacent corners
    (``ranked_corner_pairs``; a covered corner at its nearest uncovered node, or with
    ``exact_corners`` the earlier oracle: uncovered corners preferred, each grasped at its own
    position whatever lies on top), T-shirt by its shoulders or, with ``tshirt_pair="waist"``, its
    hem corners; ``config`` a ``FlingConfig`` (default when None)."""
    from skills.fling import Fling
    rig = rig or make_rig(garment)
    try:
        st = InitialStates().apply(rig.world, "crumpled", seed)
        kp = rig.world.keypoint_positions_m()
        if garment == "towel":
            corners = ("corner1", "corner2", "corner3", "corner4")
            grasps = corner_grasp_points(rig.world)
            if exact_corners:
                points = {n: kp[n] for n in corners}
                pairs = ranked_corner_pairs(rig.world, prefer_long_edge, grasps, near_m=0.0)
            else:
                points = {n: g[0] for n, g in grasps.items()}
                pairs = ranked_corner_pairs(rig.world, prefer_long_edge, grasps)
        else:
            points, pairs = kp, [TSHIRT_FLING_PAIRS[tshirt_pair]]
        held = _note_held_nodes(rig.world)
        speeds = _note_tool_speeds(rig.world)
        q0 = rig.world.joint_positions_rad()
        for a, b in pairs:
            # A pair whose plan is refused (nothing moved) falls back to the next one, as the
            # executive's grasp recovery does: the ranking's validity mask is only reach and gap,
            # and a pair inside both can still collide the wrists during the pickup.
            observe(rig.world)
            py_trees.blackboard.Blackboard.set("/params/fling", line_params(rig.world, points[a], points[b]))
            leaf = Fling("fling", "/params/fling", config)
            status, res, wall = run_leaf(leaf, rig)
            moved = not np.allclose(rig.world.joint_positions_rad(), q0, atol=1e-6)
            if status == Status.SUCCESS or moved or res.category not in (FailureCategory.CLEARANCE,
                                                                         FailureCategory.UNREACHABLE):
                break
        log = leaf.stretch_log
        return FlingTrial(seed, st.coverage, rig.world.mesh_coverage(), status.name, res.reason,
                          leaf.max_tracking_error_m, log.widths_m[-1] if log.widths_m else float("nan"),
                          log.stop_reason, wall, grasp_spread_m(rig.world, held, (a, b)),
                          reached_swing=any(s.phase == "swing" for s in leaf.tracking), pair=(a, b),
                          peak_tool_speed_m_s=speeds["peak"], release_tool_speed_m_s=speeds["release"])
    finally:
        rig.close()


@dataclass(frozen=True)
class PickPlaceTrial:
    seed: int
    status: str
    reason: str
    error_m: float  # horizontal distance of the picked node from the place point after settling


def pick_place_trial(seed: int, rig: Rig | None = None) -> PickPlaceTrial:
    """Flat towel: pick a random corner, place it 8-15 cm away in a random direction."""
    from skills.params import PickPlaceParams
    from skills.pick_place import PickPlace
    rig = rig or make_rig("towel")
    try:
        w = rig.world
        InitialStates().apply(w, "flat", seed)
        rng = np.random.default_rng(seed)
        name = f"corner{int(rng.integers(1, 5))}"
        node = w.garment.keypoints[name]
        start = w.cloth_nodes_m()[node]
        ang, dist = rng.uniform(0, 2 * np.pi), rng.uniform(0.08, 0.15)
        target = start + np.array([dist * np.cos(ang), dist * np.sin(ang), 0.0])
        target[2] = 0.0
        observe(w)
        py_trees.blackboard.Blackboard.set("/params/pp", PickPlaceParams(pixel_of(w, start), pixel_of(w, target)))
        status, res, _ = run_leaf(PickPlace("pick_place", "/params/pp"), rig)
        err = float(np.linalg.norm(w.cloth_nodes_m()[node][:2] - target[:2]))
        return PickPlaceTrial(seed, status.name, res.reason, err)
    finally:
        rig.close()


@dataclass(frozen=True)
class FoldTrial:
    seed: int
    status: str
    reason: str
    mean_error_m: float
    p90_error_m: float
    max_error_m: float


def mirror_partners(flat_nodes_m: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Node pairs mirrored across the mesh's own midline (coordinate ``axis`` negated), moving half first."""
    local = flat_nodes_m - flat_nodes_m.mean(axis=0)
    moving = np.flatnonzero(local[:, axis] < -1e-6)
    mirrored = local[moving].copy()
    mirrored[:, axis] *= -1
    d = np.linalg.norm(local[None, :, :2] - mirrored[:, None, :2], axis=2)
    return moving, np.argmin(d, axis=1)


def fold_trial(seed: int, rig: Rig | None = None) -> FoldTrial:
    """Flat towel folded along its midline (the -y half onto the +y half): distances between each
    vertex of the folded half and its mirror partner."""
    from skills.fold import Fold
    from skills.params import FoldParams
    rig = rig or make_rig("towel")
    try:
        w = rig.world
        InitialStates().apply(w, "flat", seed)
        nodes = w.cloth_nodes_m()
        moving, partner = mirror_partners(w.garment.vertices_m, axis=1)
        kp = w.garment.keypoints
        corners = sorted(("corner1", "corner2", "corner3", "corner4"), key=lambda n: w.garment.vertices_m[kp[n], 1])
        picks = [nodes[kp[n]] for n in corners[:2]]  # the -y edge's corners
        # Each place is the pick's mirror partner's current position (the flat towel may be turned).
        flat = w.garment.vertices_m
        places = []
        for n in corners[:2]:
            m = flat[kp[n]].copy()
            m[1] *= -1
            places.append(nodes[int(np.argmin(np.linalg.norm(flat[:, :2] - m[:2], axis=1)))])
        observe(w)
        py_trees.blackboard.Blackboard.set("/params/fold", FoldParams(
            tuple(pixel_of(w, p) for p in picks), tuple(pixel_of(w, p) for p in places)))
        status, res, _ = run_leaf(Fold("fold", "/params/fold"), rig)
        after = w.cloth_nodes_m()
        err = np.linalg.norm(after[moving, :2] - after[partner, :2], axis=1)
        return FoldTrial(seed, status.name, res.reason, float(err.mean()), float(np.percentile(err, 90)),
                         float(err.max()))
    finally:
        rig.close()


@dataclass(frozen=True)
class DragTrial:
    seed: int
    coverage_before: float
    coverage_drag: float
    coverage_place: float
    drag_status: str
    place_status: str


# Two upright grippers closer than this collide at the wrists on the way down: the clearance
# check refuses drags whose points lie 8-12 cm apart and plans those 0.21 m and more apart.
MIN_DRAG_GAP_M = 0.20


def predicted_catch(world, frame, pixel_px) -> list[int]:
    """Cloth nodes a gripper sent to ``pixel_px`` by the skills' grasp geometry would anchor (the
    tool lands within millimetres of the deprojected point)."""
    from skills.geometry import grasp_point_m
    return world.pinched_nodes_at(grasp_point_m(frame, pixel_px))


def tucked_grasp(world, frame, mask, catch_sleeve: bool = True):
    """Holder pixel at the mask centre; dragger at the visible node of the tucked sleeve nearest
    its cuff on the flat shirt among those at least ``MIN_DRAG_GAP_M`` from the centre whose
    pinch would catch the sleeve itself (the sleeve as far out as can be seen and grasped beside
    the holder), else the visible sleeve node farthest from the centre.

    The visible node nearest the cuff alone often lies 8-12 cm from the centre (the sleeve under
    the body, a fold of it over the body): two grippers that close collide. The farthest visible
    node alone is often the sleeve's root at the shoulder, and dragging that pulls the body
    itself. A sleeve node seen just beside the body's edge, with the body lying 1 cm above it, is
    pinched through the body layer (the fingers meet the top layer first), and the drag then
    pulls the body, not the sleeve."""
    from skills.geometry import mask_centroid_px
    g = world.garment
    nodes = world.cloth_nodes_m()
    flat = g.vertices_m
    half_body = g.spec.body_width_m / 2
    kp = g.keypoints
    # The tucked side is the one whose cuff came closest to its shoulder (the paper's Eq. 4 cue).
    def shrink(s):
        a, b = kp[f"{s}_sleeve"], kp[f"{s}_shoulder"]
        return np.linalg.norm(nodes[a, :2] - nodes[b, :2]) / np.linalg.norm(flat[a, :2] - flat[b, :2])
    side = min(("left", "right"), key=shrink)
    cuff = flat[kp[f"{side}_sleeve"]]
    sleeve = np.flatnonzero(np.sign(flat[:, 0]) == np.sign(cuff[0])) if cuff[0] != 0 else np.arange(len(flat))
    sleeve = sleeve[np.abs(flat[sleeve, 0]) > half_body + 0.01]
    visible = visible_nodes(world, frame)
    seen = [i for i in sleeve if visible[i]]
    pool = seen if seen else list(sleeve)
    centre_px = mask_centroid_px(mask)
    centre = world.camera("overhead").pixel_ray_to_plane(np.asarray(centre_px)[None], 0.0)[0]
    in_sleeve = set(sleeve.tolist())

    def catches_sleeve(i) -> bool:
        caught = predicted_catch(world, frame, pixel_of(world, nodes[i]))
        return bool(caught) and all(c in in_sleeve for c in caught)
    apart = sorted((i for i in pool if np.linalg.norm(nodes[i, :2] - centre[:2]) >= MIN_DRAG_GAP_M),
                   key=lambda i: np.linalg.norm(flat[i] - cuff))
    graspable = next((i for i in apart if catches_sleeve(i)), None) if catch_sleeve else None
    if graspable is not None:
        drag_node = graspable
    elif apart:
        drag_node = apart[0]
    else:
        drag_node = max(pool, key=lambda i: np.linalg.norm(nodes[i, :2] - centre[:2]))
    return tuple(float(v) for v in centre_px), pixel_of(world, nodes[drag_node]), drag_node


def drag_trial(seed: int, distance_m: float = PickDragConfig().drag_distance_m, catch_sleeve: bool = True) -> DragTrial:
    """Tucked-sleeve T-shirt: pick & drag (hold centre, drag the sleeve) vs a pick & place of the
    same point to where the drag would take it, each from the same start state."""
    from skills.params import PickPlaceParams
    from skills.pick_drag import PickDrag
    from skills.pick_place import PickPlace
    covs, statuses = [], []
    before = float("nan")
    reached = distance_m
    for kind in ("drag", "place"):
        rig = make_rig("tshirt")
        try:
            w = rig.world
            st = InitialStates().apply(w, "tucked_sleeve", seed)
            before = w.mesh_coverage()
            frame, mask = observe(w)
            centre_px, drag_px, _ = tucked_grasp(w, frame, mask, catch_sleeve)
            bb = py_trees.blackboard.Blackboard
            if kind == "drag":
                a, b = np.array(centre_px), np.array(drag_px)
                d = b - a
                bb.set("/params/pd", LineGraspParams(tuple((a + b) / 2), float(np.arctan2(d[1], d[0])),
                                                     float(np.linalg.norm(d))))
                leaf = PickDrag("pick_drag", "/params/pd", PickDragConfig(drag_distance_m=distance_m))
            else:
                cam = w.camera("overhead")
                c_m = cam.pixel_ray_to_plane(np.array([centre_px]), 0.0)[0]
                p_m = cam.pixel_ray_to_plane(np.array([drag_px]), 0.0)[0]
                away = (p_m - c_m)[:2] / np.linalg.norm((p_m - c_m)[:2])
                place = p_m.copy()
                place[:2] += reached * away  # as far as the drag went
                bb.set("/params/pp", PickPlaceParams(drag_px, pixel_of(w, place)))
                leaf = PickPlace("pick_place", "/params/pp")
            status, res, _ = run_leaf(leaf, rig)
            if kind == "drag" and leaf.last_plan is not None:
                reached = leaf.last_plan.drag_distance_m
            covs.append(w.mesh_coverage())
            statuses.append(f"{status.name} {res.reason}".strip())
        finally:
            rig.close()
    return DragTrial(seed, before, covs[0], covs[1], statuses[0], statuses[1])


def planning_times_ms(repeats: int = 20) -> dict[str, tuple[float, float]]:
    """Median (with clearance check, without) planning time per primitive on a crumpled towel's
    overhead frame: pixels -> grasp points -> IK -> trajectories, no execution."""
    from skills.base import SkillInputs
    from skills.fling import plan_fling, plan_swing
    from skills.fold import plan_fold
    from skills.geometry import mask_centroid_px
    from skills.motion import MotionPlanner
    from skills.params import FoldParams, PickPlaceParams
    from skills.pick_drag import plan_pick_drag
    from skills.pick_place import plan_pick_place
    rig = make_rig("towel")
    try:
        w = rig.world
        InitialStates().apply(w, "flat", 0)
        frame, mask = observe(w)
        kp = w.keypoint_positions_m()
        q0 = w.joint_positions_rad()
        c = kp["corner1"] * 0 + w.cloth_nodes_m().mean(axis=0)
        centre_px = tuple(float(v) for v in mask_centroid_px(mask))
        corners = sorted(kp, key=lambda n: kp[n][1])
        lo, hi = corners[:2], corners[2:]
        cases = {
            "fling": (plan_fling, line_params(w, kp[lo[0]], kp[lo[1]])),
            "pick_place": (plan_pick_place, PickPlaceParams(pixel_of(w, kp["corner1"]),
                                                            pixel_of(w, 0.5 * (kp["corner1"] + c)))),
            "pick_drag": (plan_pick_drag, line_params(w, 0.9 * c + 0.1 * kp["corner1"], kp["corner3"])),
            "fold": (plan_fold, FoldParams(tuple(pixel_of(w, kp[n]) for n in lo),
                                           tuple(pixel_of(w, kp[n]) for n in sorted(hi, key=lambda n: kp[n][0])))),
        }
        del centre_px
        out = {}
        for checked in (True, False):
            clearance = rig.deps["clearance"] if checked else _NoClearance()
            motion = MotionPlanner(rig.deps["dual_arm"], rig.deps["ik"], rig.deps["planner"], clearance)
            for name, (fn, params) in cases.items():
                inputs = SkillInputs(params, frame, mask, q0)
                times = []
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    plan = fn(motion, inputs)
                    times.append((time.perf_counter() - t0) * 1e3)
                out.setdefault(name, []).append(float(np.median(times)))
                if name == "fling":
                    q_line = plan.phases[5].trajectory.positions_at(1e9)
                    times = []
                    for _ in range(repeats):
                        t0 = time.perf_counter()
                        plan_swing(motion, q_line, plan.start_width_m, q0, _default_fling())
                        times.append((time.perf_counter() - t0) * 1e3)
                    out.setdefault("fling re-plan after stretch", []).append(float(np.median(times)))
        return {k: (v[0], v[1]) for k, v in out.items()}
    finally:
        rig.close()


class _NoClearance:
    def check(self, traj):
        return True


def _default_fling():
    from skills.config import FlingConfig
    return FlingConfig()


# Held nodes farther than this (flat mesh) from the grasped keypoint belong to another layer: the
# keypoint's own patch is within ~4 cm (grasp radius 2 cm, 2.5 cm mesh spacing).
FLING_CLEAN_SPREAD_M = 0.06


def _summary(name, values, fmt="{:.3f}"):
    v = np.asarray(values, dtype=float)
    return f"{name}: mean {fmt.format(v.mean())}, min {fmt.format(v.min())}, max {fmt.format(v.max())} (n={len(v)})"


def _drag_distance_m(text: str) -> float:
    v = float(text)
    if not (np.isfinite(v) and v >= PickDragConfig().min_drag_distance_m):
        raise argparse.ArgumentTypeError(f"must be at least the skill's minimum drag "
                                         f"{PickDragConfig().min_drag_distance_m} m, got {text}")
    return v


def _write_fling_record(args, argv, garment: str, seeds, trials: list[FlingTrial]) -> None:
    """``results.json`` of one garment's fling trials with the provenance block every record has."""
    import json
    import sys
    from dataclasses import asdict
    from pathlib import Path

    from executive.jsonable import to_plain
    from executive.provenance import describe
    from skills.config import FlingConfig

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    config = {"fling": to_plain(FlingConfig()), "garment": garment, "tshirt_pair": args.tshirt_pair,
              "towel_pair": args.towel_pair, "towel_grasp": args.towel_grasp}
    meta = describe(config, sys.argv[1:] if argv is None else argv, "benchmarks.skills", seeds, {})
    rows = [to_plain(asdict(t)) for t in trials]
    flung = [t.coverage_after for t in trials if t.reached_swing]
    summary = {"mean_coverage_before": float(np.mean([t.coverage_before for t in trials])),
               "mean_coverage_after": float(np.mean([t.coverage_after for t in trials])),
               "flung": len(flung), "mean_coverage_after_flung": float(np.mean(flung)) if flung else None}
    path = out / f"results-{garment}.json"
    path.write_text(json.dumps({"meta": dict(meta), "summary": summary, "trials": rows}, indent=1) + "\n")
    print(f"fling {garment}: wrote {path}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description="Skill-level figures in the pybullet dry-run")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0, help="seeds first-seed .. first-seed + seeds - 1 "
                    "(e.g. 10 for held-out fling seeds)")
    ap.add_argument("--only", default="", help="plan | pick_place | fold | fling | drag (default: all)")
    # long-edge by default: held by a short edge the towel hangs its long way down and its free end
    # narrows (ranked_corner_pairs), so the fling spreads less of it.
    ap.add_argument("--towel-pair", choices=("farthest", "long-edge"), default="long-edge",
                    help="fling: which adjacent towel corners (see adjacent_corner_pair)")
    ap.add_argument("--fling-garments", default="towel,tshirt", help="fling: comma-separated garments")
    ap.add_argument("--towel-grasp", choices=("uncovered", "exact"), default="uncovered",
                    help="fling: a covered towel corner grasped at its nearest uncovered node (default) or at "
                         "the corner's own position, whatever layer lies on top")
    ap.add_argument("--out", default=None, help="fling: also write results.json (the trials and the provenance "
                    "block: commit, configuration, seeds and their split, packages) into this folder")
    ap.add_argument("--tshirt-pair", choices=tuple(TSHIRT_FLING_PAIRS), default="shoulders",
                    help="fling: the T-shirt keypoints held (their true nodes)")
    ap.add_argument("--drag-distance", type=_drag_distance_m, default=PickDragConfig().drag_distance_m,
                    help="drag: how far the dragging arm pulls (m; default the skill's)")
    ap.add_argument("--drag-grasp", choices=("sleeve", "any-layer"), default="sleeve",
                    help="drag: the sleeve point must be one whose pinch catches the sleeve (default) or "
                         "any visible sleeve point, whatever layer its pinch catches")
    args = ap.parse_args(argv)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    if args.only in ("", "plan"):
        for name, (with_c, without_c) in planning_times_ms().items():
            print(f"planning {name}: {with_c:.1f} ms median (with clearance checks), {without_c:.1f} ms without")
    if args.only in ("", "pick_place"):
        trials = [pick_place_trial(s) for s in seeds]
        for t in trials:
            print(f"pick_place seed {t.seed}: {t.status} {t.reason} error {t.error_m * 100:.2f} cm")
        print(_summary("pick_place error (m)", [t.error_m for t in trials]),
              f"; within 3 cm: {sum(t.error_m <= 0.03 for t in trials)}/{len(trials)}")
    if args.only in ("", "fold"):
        trials = [fold_trial(s) for s in seeds]
        for t in trials:
            print(f"fold seed {t.seed}: {t.status} {t.reason} mirror error mean {t.mean_error_m * 100:.2f} cm, "
                  f"p90 {t.p90_error_m * 100:.2f} cm, max {t.max_error_m * 100:.2f} cm")
        print(_summary("fold p90 mirror error (m)", [t.p90_error_m for t in trials]))
    if args.only in ("", "fling"):
        for garment in args.fling_garments.split(","):
            trials = []
            for s in seeds:  # each line as its trial ends: a T-shirt trial takes ~1 min
                t = fling_trial(garment, s, prefer_long_edge=args.towel_pair == "long-edge",
                                exact_corners=args.towel_grasp == "exact", tshirt_pair=args.tshirt_pair)
                trials.append(t)
                print(f"fling {garment} seed {t.seed} ({'-'.join(t.pair)}): coverage {t.coverage_before:.3f} -> {t.coverage_after:.3f} "
                      f"[{t.status} {t.reason}] stretch {t.stretch_width_m:.2f} m ({t.stretch_reason}) "
                      f"grasp spread {t.grasp_spread_m * 100:.0f} cm, "
                      f"track {t.max_tracking_error_m * 1000:.1f} mm, tool speed peak {t.peak_tool_speed_m_s:.2f} m/s "
                      f"/ at release {t.release_tool_speed_m_s:.2f} m/s, {t.wall_s:.1f} s wall", flush=True)
            print(f"fling {garment}: mean coverage {np.mean([t.coverage_before for t in trials]):.3f} -> "
                  f"{np.mean([t.coverage_after for t in trials]):.3f} over {len(trials)} seeds; "
                  f"max tracking error {max(t.max_tracking_error_m for t in trials) * 1000:.1f} mm; "
                  f"{sum(t.reached_swing for t in trials)}/{len(trials)} reached the swing"
                  + (f" (towel pair rule: {args.towel_pair}, covered corners: {args.towel_grasp})"
                     if garment == "towel" else ""))
            if args.out:
                _write_fling_record(args, argv, garment, seeds, trials)
            clean = [t for t in trials if t.grasp_spread_m <= FLING_CLEAN_SPREAD_M]
            if clean:
                print(f"fling {garment}, grasps within {FLING_CLEAN_SPREAD_M * 100:.0f} cm of the keypoints "
                      f"(seeds {[t.seed for t in clean]}): mean coverage "
                      f"{np.mean([t.coverage_before for t in clean]):.3f} -> {np.mean([t.coverage_after for t in clean]):.3f}")
    if args.only in ("", "drag"):
        trials = [drag_trial(s, args.drag_distance, args.drag_grasp == "sleeve") for s in seeds]
        for t in trials:
            print(f"tucked_sleeve seed {t.seed}: coverage {t.coverage_before:.3f} -> drag {t.coverage_drag:.3f} "
                  f"[{t.drag_status}] / pick&place {t.coverage_place:.3f} [{t.place_status}]")
        print(f"tucked_sleeve: mean coverage {np.mean([t.coverage_before for t in trials]):.3f} -> pick&drag "
              f"{np.mean([t.coverage_drag for t in trials]):.3f}, pick&place {np.mean([t.coverage_place for t in trials]):.3f}"
              f" over {len(trials)} seeds; drag > place on {sum(t.coverage_drag > t.coverage_place for t in trials)}")


if __name__ == "__main__":
    main()
