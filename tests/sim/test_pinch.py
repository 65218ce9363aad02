import numpy as np

from sim.pinch import pinched_nodes, point_triangle_distance_m

# one 4 cm triangle in the table plane, its centroid 2.3 cm from every corner
TRI_NODES = np.array([[0.0, 0.0, 0.0], [0.04, 0.0, 0.0], [0.02, 0.0346, 0.0], [0.2, 0.2, 0.0]])
TRIS = np.array([[0, 1, 2]])


def test_point_triangle_distance_inside_and_outside():
    corners = TRI_NODES[TRIS]
    centroid = TRI_NODES[:3].mean(axis=0)
    assert abs(point_triangle_distance_m(centroid + [0, 0, 0.01], corners)[0] - 0.01) < 1e-12
    # beyond the first edge (y < 0): the distance is to that edge, not to the plane
    d = point_triangle_distance_m(np.array([0.02, -0.03, 0.0]), corners)[0]
    assert abs(d - 0.03) < 1e-12


def test_a_pinch_on_a_triangle_centre_catches_its_corners():
    centroid = TRI_NODES[:3].mean(axis=0) + [0, 0, 0.005]
    assert np.linalg.norm(TRI_NODES - centroid, axis=1).min() > 0.02  # a node-only test would miss
    assert pinched_nodes(TRI_NODES, TRIS, centroid, 0.02, 3) == [0, 1, 2]


def test_no_surface_within_the_radius_catches_nothing():
    assert pinched_nodes(TRI_NODES, TRIS, np.array([0.02, 0.01, 0.05]), 0.02, 3) == []
    assert pinched_nodes(TRI_NODES, TRIS, np.array([0.1, 0.1, 0.0]), 0.02, 3) == []


def test_a_lone_node_is_topped_up_with_its_nearest_neighbours():
    nodes = np.array([[0.0, 0, 0], [0.03, 0, 0], [0.0, 0.035, 0], [0.5, 0.5, 0]])
    got = pinched_nodes(nodes, np.zeros((0, 3), int), np.array([0.0, 0.0, 0.005]), 0.02, 3)
    assert got == [0, 1, 2]


def test_only_the_layer_the_fingers_meet_is_caught():
    # two nodes of the top layer at the pinch, a third node of another layer passing through it
    rest = np.array([[0.0, 0, 0], [0.02, 0, 0], [0.40, 0, 0], [0.03, 0.0, 0]])
    now = np.array([[0.0, 0, 0.004], [0.015, 0, 0.004], [0.005, 0.005, 0.0], [0.03, 0.0, 0.004]])
    pinch = np.array([0.0, 0.0, 0.008])
    assert 2 in pinched_nodes(now, np.zeros((0, 3), int), pinch, 0.02, 3)
    got = pinched_nodes(now, np.zeros((0, 3), int), pinch, 0.02, 3, rest_nodes_m=rest, max_rest_spread_m=0.06)
    assert got == [0, 1, 3]
