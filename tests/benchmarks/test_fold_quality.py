"""benchmarks.fold_quality's residual split (pure numpy; the episodes themselves are not run here)."""
import numpy as np
import pytest

from benchmarks.fold_quality import layer_residuals
from executive.fold_judge import ideal_folded_xy, towel_fold_lines
from sim.garments import TowelSpec, towel_mesh


def _towel():
    mesh = towel_mesh(TowelSpec())
    return mesh.vertices_m, dict(mesh.keypoints)


def test_a_perfect_fold_has_no_residual_in_any_layer():
    flat, kp = _towel()
    ideal = ideal_folded_xy(flat, towel_fold_lines(flat[:, :2], kp)[0])
    layers = layer_residuals(np.column_stack([ideal, np.zeros(len(ideal))]), flat, kp, "towel")
    assert sum(layer.n_nodes for layer in layers) == len(flat)
    assert all(layer.mean_distance_m < 1e-9 for layer in layers)


def test_a_slid_layer_shows_as_its_offset():
    flat, kp = _towel()
    folds = towel_fold_lines(flat[:, :2], kp)[0]
    ideal = ideal_folded_xy(flat, folds)
    # Slide the nodes the first fold left in place (its stay half, both later layers) by 3 cm.
    from executive.fold_judge import _signed_side
    stay = ~(_signed_side(flat[:, :2], folds[0]) * folds[0].side > 0)
    moved = ideal.copy()
    moved[stay] += 0.03 * np.array([0.0, 1.0])
    layers = {layer.layer: layer for layer in layer_residuals(np.column_stack([moved, np.zeros(len(moved))]),
                                                              flat, kp, "towel")}
    # Rigid alignment splits the slide between the halves: the layers part by the full 3 cm.
    stay_layers = [l for name, l in layers.items() if name[0] == "-"]
    carried_layers = [l for name, l in layers.items() if name[0] == "c"]
    gap = np.mean([l.across_first_m for l in stay_layers]) - np.mean([l.across_first_m for l in carried_layers])
    assert abs(gap) == pytest.approx(0.03, abs=0.003)


def test_keep_nodes_before_records_only_the_calls_it_is_asked_to_and_passes_results_through():
    from benchmarks.fold_quality import keep_nodes_before

    class Backend:
        def __init__(self):
            self.z = 0.0

        def cloth_nodes_m(self):
            return np.full((2, 3), self.z)

        def capture(self, camera="overhead"):
            self.z += 1.0  # the recorded nodes must be the ones from before the call
            return camera

    b = Backend()
    kept = keep_nodes_before(b, "capture", lambda camera="overhead": camera == "overhead")
    assert b.capture() == "overhead" and b.capture("front") == "front" and b.capture(camera="overhead") == "overhead"
    assert [float(n[0, 0]) for n in kept] == [0.0, 2.0]
