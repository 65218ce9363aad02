"""Which cloth nodes a closing gripper catches.

The fingers pinch whatever cloth *surface* passes through the pinch region, not only the mesh
nodes inside it: on the T-shirt's 4 cm mesh a triangle's centre lies 2.3 cm from its corners, so
a node-only test with a 2 cm region misses a gripper closing squarely on the shirt. When the
region falls between nodes, a triangle that passes within it contributes its three nodes.
"""
from __future__ import annotations

import numpy as np


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18), 0.0, 1.0)
    return np.linalg.norm(a + t[:, None] * ab - p, axis=1)


def point_triangle_distance_m(point_m: np.ndarray, corners_m: np.ndarray) -> np.ndarray:
    """Distance (M,) from one point (3,) to each triangle (M, 3, 3): to the plane when the point's
    projection falls inside, else to the nearest edge."""
    p = np.asarray(point_m, dtype=float)
    a, b, c = corners_m[:, 0], corners_m[:, 1], corners_m[:, 2]
    n = np.cross(b - a, c - a)
    n_len = np.linalg.norm(n, axis=1)
    ok = n_len > 1e-12  # a collapsed triangle has no plane: its edges decide
    n_hat = np.where(ok[:, None], n / np.maximum(n_len, 1e-12)[:, None], 0.0)
    plane_d = np.einsum("ij,ij->i", p - a, n_hat)
    q = p - plane_d[:, None] * n_hat
    # inside when q is on the inner side of all three edges (same sign as the normal)
    inside = ok.copy()
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(v - u, q - u), n) >= 0
    pp = np.broadcast_to(p, a.shape)
    edge = np.minimum.reduce([_point_segment_distance(pp, a, b), _point_segment_distance(pp, b, c),
                              _point_segment_distance(pp, c, a)])
    return np.where(inside, np.abs(plane_d), edge)


def pinched_nodes(nodes_m: np.ndarray, triangles: np.ndarray, pinch_m: np.ndarray, radius_m: float,
                  min_nodes: int, rest_nodes_m: np.ndarray | None = None,
                  max_rest_spread_m: float | None = None, top_layer_tol_m: float | None = 0.003) -> list[int]:
    """Node indices caught by a gripper closing at ``pinch_m``: the nodes within ``radius_m``; when
    the region falls between nodes, the corners of the triangles passing within it; when that is
    fewer than ``min_nodes``, topped up with the nearest nodes within twice the radius (one node
    carrying the cloth pulls long strands). Empty when no cloth surface comes within ``radius_m``.

    Triangles count only when no node is inside, so on a mesh fine enough for nodes to be caught
    (the towel's 2.5 cm) the patch is just the nodes inside the region.

    With ``rest_nodes_m`` (the flat mesh) only the layer the fingers meet is caught: nodes whose
    rest position lies within ``max_rest_spread_m`` of the first node's. Fingers closing from above
    meet the top layer first, so the first node is the nearest of the caught nodes within
    ``top_layer_tol_m`` of the highest one (None: the nearest caught node): a sleeve lying over the
    body is taken, not the body under it, whose node may lie nearer the grasp point, which sits
    below the seen surface by the grasp depth. Without
    self-collision the layers of a pile pass through each other, and a pinch region on a corner
    would also hold the layers under it, far from the corner on the cloth, so the lifted cloth
    would hang folded.
    """
    nodes_m = np.asarray(nodes_m, dtype=float)
    dist = np.linalg.norm(nodes_m - pinch_m, axis=1)
    caught = set(np.flatnonzero(dist <= radius_m).tolist())
    if not caught:
        tri = np.asarray(triangles, dtype=int).reshape(-1, 3)
        if len(tri):
            caught = set(tri[point_triangle_distance_m(pinch_m, nodes_m[tri]) <= radius_m].reshape(-1).tolist())
    if not caught:
        return []
    same_layer = np.ones(len(nodes_m), bool)
    if rest_nodes_m is not None and max_rest_spread_m is not None:
        rest = np.asarray(rest_nodes_m, dtype=float)
        pool = caught
        if top_layer_tol_m is not None:
            top = max(nodes_m[i, 2] for i in caught)
            pool = [i for i in caught if nodes_m[i, 2] >= top - top_layer_tol_m]
        first = min(pool, key=lambda i: dist[i])
        same_layer = np.linalg.norm(rest - rest[first], axis=1) <= max_rest_spread_m
        caught = {i for i in caught if same_layer[i]}
    if len(caught) < min_nodes:
        near = [i for i in np.argsort(dist) if same_layer[i]][:min_nodes]
        caught |= {int(i) for i in near if dist[i] <= 2 * radius_m}
    return sorted(int(i) for i in caught)
