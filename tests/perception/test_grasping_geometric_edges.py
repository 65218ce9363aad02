import numpy as np

from perception.grasping.geometric import GeometricGraspConfig, GeometricGraspPolicy, line_grasp_pixels
from perception.keypoints.heuristic import HeuristicKeypointDetector
from perception.mask import FabricMasker
from perception.synthetic import overhead_camera, render_flat_frame, towel_outline


def _scene(outline):
    frame = render_flat_frame(overhead_camera(), [outline])
    return frame, FabricMasker().mask(frame)


def _near(p, q, tol_px):
    return float(np.linalg.norm(np.asarray(p) - np.asarray(q))) < tol_px


def test_with_towel_corners_the_first_flings_hold_adjacent_corners():
    frame, mask = _scene(towel_outline(0.5, 0.35).placed(np.deg2rad(20)))
    kps = HeuristicKeypointDetector().detect(frame, mask, "towel")
    corners = [kps.uv(f"corner{i}") for i in range(1, 5)]
    assert all(c is not None for c in corners)
    acts = GeometricGraspPolicy().candidates(frame, mask, "fling", keypoints=kps, k=12)
    edges = [a for a in acts if a.width_px is not None]
    assert len(edges) == 4 and acts[:4] == edges  # edge flings rank above every centre line
    adjacent = {(0, 1), (1, 2), (2, 3), (3, 0)}
    for a in edges:
        p1, p2 = line_grasp_pixels(a)
        assert mask[int(round(p1[1])), int(round(p1[0]))] and mask[int(round(p2[1])), int(round(p2[0]))]
        i = min(range(4), key=lambda j: np.linalg.norm(corners[j] - p1))
        j = min(range(4), key=lambda j: np.linalg.norm(corners[j] - p2))
        assert _near(corners[i], p1, 15) and _near(corners[j], p2, 15)
        assert (i, j) in adjacent or (j, i) in adjacent  # never a diagonal
    # the long edge first (0.5 m vs 0.35 m)
    assert edges[0].width_px > edges[-1].width_px * 1.2


def test_without_keypoints_flings_are_centre_lines_only():
    frame, mask = _scene(towel_outline(0.5, 0.35))
    acts = GeometricGraspPolicy().candidates(frame, mask, "fling", k=12)
    assert acts and all(a.width_px is None for a in acts)


def test_pick_place_on_an_off_centre_cloth_pulls_back_toward_the_view_centre():
    # a towel 0.25 m toward world -y (image bottom): the best pull must not point further down
    frame, mask = _scene(towel_outline(0.4, 0.3).placed(0.0, (0.0, -0.25)))
    acts = GeometricGraspPolicy().candidates(frame, mask, "pick_place", k=4)
    assert all(np.sin(a.angle_rad) < 0 for a in acts)  # image v decreases: toward the centre
    centred = _scene(towel_outline(0.4, 0.3).placed(np.deg2rad(10)))
    # centred, no pull direction is favoured: the farthest corners still rank first either way
    acts = GeometricGraspPolicy().candidates(*centred, "pick_place", k=4)
    assert {np.sign(np.sin(a.angle_rad)) for a in acts[:4]} == {-1.0, 1.0}


def _undetected(kps, *names):
    from dataclasses import replace
    return replace(kps, keypoints=tuple(replace(k, visible=False) if k.name in names else k for k in kps.keypoints))


def test_an_open_towel_with_only_diagonal_corners_detected_is_flung_by_its_outline_corners():
    frame, mask = _scene(towel_outline(0.5, 0.35).placed(np.deg2rad(15)))
    kps = HeuristicKeypointDetector().detect(frame, mask, "towel")
    corners = [kps.uv(f"corner{i}") for i in range(1, 5)]
    diagonal_only = _undetected(kps, "corner1", "corner3")
    acts = GeometricGraspPolicy().candidates(frame, mask, "fling", keypoints=diagonal_only, k=12)
    edges = [a for a in acts if a.width_px is not None]
    assert len(edges) == 4 and acts[:4] == edges
    for a in edges:  # each holds two adjacent true corners, found from the outline
        p1, p2 = line_grasp_pixels(a)
        i = min(range(4), key=lambda j: np.linalg.norm(corners[j] - p1))
        j = min(range(4), key=lambda j: np.linalg.norm(corners[j] - p2))
        assert _near(corners[i], p1, 15) and _near(corners[j], p2, 15) and (i - j) % 2 == 1
    off = GeometricGraspPolicy(GeometricGraspConfig(outline_corner_rectangularity=None))
    assert all(a.width_px is None for a in off.candidates(frame, mask, "fling", keypoints=diagonal_only, k=12))


def test_a_pile_has_no_outline_corners():
    from perception.grasping.towel_corners import outline_corners
    yy, xx = np.mgrid[:240, :320]
    blob = ((xx - 160) ** 2 / 70 ** 2 + (yy - 120) ** 2 / 50 ** 2) < 1  # an ellipse fills ~0.79 of its box
    assert outline_corners(blob, 0.85) is None
    rect = np.zeros((240, 320), bool)
    rect[60:180, 80:260] = True
    c = outline_corners(rect, 0.85)
    # named by the paper's rule: corner1 nearest the top-left, then clockwise on screen
    assert [tuple(np.round(c.uv(f"corner{i}"))) for i in range(1, 5)] == [(80, 60), (259, 60), (259, 179),
                                                                           (80, 179)]


def test_outline_edges_follow_detected_edges_the_arms_cannot_reach():
    # Corners 1 and 4 detected: their edge (the left one, along image v) is the only detected
    # edge. Where the reach test refuses the left part of the image, the outline's edges that the
    # arms do reach come next, before any centre line.
    frame, mask = _scene(towel_outline(0.5, 0.35))
    kps = _undetected(HeuristicKeypointDetector().detect(frame, mask, "towel"), "corner2", "corner3")
    free = GeometricGraspPolicy().candidates(frame, mask, "fling", keypoints=kps, k=12)
    assert free[0].width_px is not None and abs(np.sin(free[0].angle_rad)) > 0.9  # the detected edge
    assert sum(a.width_px is not None for a in free) == 4  # and three outline edges, not it again
    cols = mask.any(axis=0).nonzero()[0]
    left_edge_u = cols.min() + 30

    def reach(uv):
        return np.asarray(uv)[:, 0] > left_edge_u

    acts = GeometricGraspPolicy(reachable=reach).candidates(frame, mask, "fling", keypoints=kps, k=12)
    edges = [a for a in acts if a.width_px is not None]
    assert edges and acts[:len(edges)] == edges
    assert all(min(p[0] for p in line_grasp_pixels(a)) > left_edge_u for a in edges)


def test_tshirt_flings_hold_the_hem_corners_first_by_default():
    from perception.synthetic import tshirt_outline
    frame, mask = _scene(tshirt_outline())
    kps = HeuristicKeypointDetector().detect(frame, mask, "tshirt")
    waist = [kps.uv("left_waist"), kps.uv("right_waist")]
    shoulders = [kps.uv("left_shoulder"), kps.uv("right_shoulder")]

    def holds(a, pts):
        p1, p2 = line_grasp_pixels(a)
        return (_near(p1, pts[0], 15) and _near(p2, pts[1], 15)) or (_near(p1, pts[1], 15) and _near(p2, pts[0], 15))

    first = GeometricGraspPolicy().candidates(frame, mask, "fling", keypoints=kps, k=12)[0]
    assert holds(first, waist)
    cfg = GeometricGraspConfig(tshirt_fling_first="shoulders")
    assert holds(GeometricGraspPolicy(cfg).candidates(frame, mask, "fling", keypoints=kps, k=12)[0], shoulders)


def test_an_open_towel_gets_two_arm_edge_pulls_ranked_above_one_arm_pulls():
    frame, mask = _scene(towel_outline(0.5, 0.35).placed(np.deg2rad(10)))
    kps = HeuristicKeypointDetector().detect(frame, mask, "towel")
    corners = [kps.uv(f"corner{i}") for i in range(1, 5)]
    on = GeometricGraspConfig(edge_pull_px=30.0)
    acts = GeometricGraspPolicy(on).candidates(frame, mask, "pick_place", keypoints=kps, k=12)
    pairs = [a for a in acts if a.pair_px is not None]
    assert len(pairs) == 4 and acts[:4] == pairs
    centre = np.mean(corners, axis=0)
    for a in pairs:
        p1, p2 = np.asarray(a.center_px), np.asarray(a.pair_px)
        # the two ends of one edge (adjacent corners, a few px inside), pulled away from the centre
        i = min(range(4), key=lambda j: np.linalg.norm(corners[j] - p1))
        j = min(range(4), key=lambda j: np.linalg.norm(corners[j] - p2))
        assert _near(corners[i], p1, 15) and _near(corners[j], p2, 15) and (i - j) % 2 == 1
        d = np.array([np.cos(a.angle_rad), np.sin(a.angle_rad)])
        assert d @ ((p1 + p2) / 2 - centre) > 0 and abs(d @ (p2 - p1)) < 0.05 * np.linalg.norm(p2 - p1)
    # only for a towel, and only when switched on (off by default)
    assert not any(a.pair_px for a in GeometricGraspPolicy(on).candidates(frame, mask, "pick_place", k=12))
    off = GeometricGraspPolicy()
    assert not any(a.pair_px for a in off.candidates(frame, mask, "pick_place", keypoints=kps, k=12))


def test_the_edge_with_raised_cloth_beside_it_is_pulled_first():
    from dataclasses import replace
    frame, mask = _scene(towel_outline(0.5, 0.35))
    kps = HeuristicKeypointDetector().detect(frame, mask, "towel")
    vs, _ = np.nonzero(mask)
    policy = GeometricGraspPolicy(GeometricGraspConfig(edge_pull_px=30.0))

    def up_and_down(depth):
        acts = [a for a in policy.candidates(replace(frame, depth_m=depth), mask, "pick_place", keypoints=kps, k=12)
                if a.pair_px]
        return (next(a.value for a in acts if np.sin(a.angle_rad) < -0.9),
                next(a.value for a in acts if np.sin(a.angle_rad) > 0.9))
    flat_up, flat_down = up_and_down(frame.depth_m)
    assert abs(flat_up - flat_down) < 1e-6  # the two long edges tie on a flat towel
    for rows, pulled_up in ((slice(None, vs.min() + 25), True), (slice(vs.max() - 25, None), False)):
        depth = frame.depth_m.copy()
        ridge = np.zeros_like(mask)
        ridge[rows] = True
        depth[mask & ridge] -= 0.03  # a pleat along one long edge
        up, down = up_and_down(depth)
        assert (up > down + 0.3) if pulled_up else (down > up + 0.3)


def test_edge_pulls_of_a_towel_off_the_view_centre_pull_it_back_first():
    frame, mask = _scene(towel_outline(0.5, 0.35).placed(0.0, (0.0, 0.12)))  # toward image -v
    kps = HeuristicKeypointDetector().detect(frame, mask, "towel")

    def down_and_up(policy):
        acts = [a for a in policy.candidates(frame, mask, "pick_place", keypoints=kps, k=12) if a.pair_px]
        return (next(a.value for a in acts if np.sin(a.angle_rad) > 0.9),
                next(a.value for a in acts if np.sin(a.angle_rad) < -0.9))
    down, up = down_and_up(GeometricGraspPolicy(GeometricGraspConfig(edge_pull_px=30.0)))
    assert down > up + 0.1  # the bottom edge, pulled down toward the centre, first
    # without the pull back to the centre the two long edges tie
    down, up = down_and_up(GeometricGraspPolicy(GeometricGraspConfig(edge_pull_px=30.0, recentre_scale_px=1e9)))
    assert abs(down - up) < 1e-6
