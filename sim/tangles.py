"""Threaded cloth: mesh edges that pass through another triangle of the same cloth.

Real fabric cannot pass through itself, but pybullet's self-collision only tests nodes against
faces, so on a coarse mesh an edge can slip through a layer between two steps. Once it has, the
self-contact holds the thread in place: the edge stays stretched at rest (to several times its rest
length, for a whole episode) and the contact keeps pushing. A stretched edge that pierces a triangle it does not belong to is the measurable sign.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import ConfigError
from sim.garments import mesh_edges


def segment_hits_triangles(p: np.ndarray, q: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Whether the open segment p-q crosses each triangle (M, 3, 3); a segment lying in a
    triangle's plane counts as not crossing it."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    d = np.asarray(q, dtype=float) - np.asarray(p, dtype=float)
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(det) > 1e-12
    inv = 1.0 / np.where(ok, det, 1.0)
    s = p - a
    u = inv * np.einsum("ij,ij->i", s, h)
    sq = np.cross(s, e1)
    v = inv * (sq @ d)
    t = inv * np.einsum("ij,ij->i", e2, sq)
    return ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < 1)


@dataclass(frozen=True)
class ThreadReport:
    """Edges stretched beyond ``min_strain`` and, of those, the ones piercing another triangle."""

    stretched_edges: int
    threaded_edges: int
    max_strain: float  # (length / rest length) - 1 of the most stretched edge


def thread_report(nodes_m: np.ndarray, triangles: np.ndarray, rest_nodes_m: np.ndarray,
                  min_strain: float = 0.3) -> ThreadReport:
    """Count threaded edges. Only edges stretched beyond ``min_strain`` are tested: a thread holds
    its edge stretched, and testing every edge against every triangle would cost ~10x more."""
    nodes = np.asarray(nodes_m, dtype=float)
    rest = np.asarray(rest_nodes_m, dtype=float)
    if nodes.shape != rest.shape or nodes.ndim != 2 or nodes.shape[1] != 3:
        raise ConfigError(f"nodes {nodes.shape} and rest nodes {rest.shape} must both be (N, 3)")
    if not np.all(np.isfinite(nodes)):
        raise ConfigError("nodes must be finite to look for threads")
    if not min_strain >= 0:
        raise ConfigError(f"min_strain must be >= 0, got {min_strain}")
    tri = np.asarray(triangles, dtype=int).reshape(-1, 3)
    edges = mesh_edges(tri)
    rest_len = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
    strain = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1) / np.maximum(rest_len, 1e-12) - 1
    stretched = np.flatnonzero(strain > min_strain)
    threaded = 0
    for k in stretched:
        i, j = edges[k]
        others = tri[~np.any((tri == i) | (tri == j), axis=1)]
        threaded += bool(np.any(segment_hits_triangles(nodes[i], nodes[j], nodes[others])))
    return ThreadReport(int(len(stretched)), int(threaded), float(strain.max()) if len(strain) else 0.0)
