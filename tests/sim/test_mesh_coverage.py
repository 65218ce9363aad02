import numpy as np
import pytest

from kinematics.errors import ConfigError
from sim.coverage import covered_area_m2, mesh_coverage
from sim.garments import TowelSpec, TShirtSpec, make_mesh


def test_flat_garments_cover_one():
    for spec in (TowelSpec(), TShirtSpec()):
        m = make_mesh(spec)
        assert mesh_coverage(m.vertices_m, m.triangles, m.flat_area_m2) == pytest.approx(1.0, abs=0.01)


def test_towel_folded_in_half_covers_half_not_zero():
    # Layers overlap exactly: an even-odd fill would cancel them, the union must count them once.
    m = make_mesh(TowelSpec())
    v = m.vertices_m.copy()
    right = v[:, 0] > 0
    v[right, 0] = -v[right, 0]
    v[right, 2] = 0.01
    assert mesh_coverage(v, m.triangles, m.flat_area_m2) == pytest.approx(0.5, abs=0.01)


def test_coverage_ignores_height_and_translation_but_not_scale():
    m = make_mesh(TowelSpec())
    v = m.vertices_m + [0.3, -0.2, 0.4]
    assert covered_area_m2(v, m.triangles) == pytest.approx(0.2, rel=0.01)
    v2 = m.vertices_m * [0.5, 1.0, 1.0]
    assert covered_area_m2(v2, m.triangles) == pytest.approx(0.1, rel=0.01)


def test_stretched_triangles_take_the_slow_path_correctly():
    v = np.array([[0, 0, 0], [0.5, 0, 0], [0, 0.4, 0]], dtype=float)
    assert covered_area_m2(v, np.array([[0, 1, 2]])) == pytest.approx(0.1, rel=0.01)


@pytest.mark.parametrize("nodes,tris", [
    (np.full((3, 3), np.nan), np.array([[0, 1, 2]])),
    (np.zeros((3, 2)), np.array([[0, 1, 2]])),
    (np.zeros((3, 3)), np.array([[0, 1, 5]])),
])
def test_bad_input_raises(nodes, tris):
    with pytest.raises(ConfigError):
        covered_area_m2(nodes, tris)


def test_bad_flat_area_raises():
    m = make_mesh(TowelSpec())
    with pytest.raises(ConfigError):
        mesh_coverage(m.vertices_m, m.triangles, 0.0)
