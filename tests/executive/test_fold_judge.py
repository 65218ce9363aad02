import numpy as np
import pytest

from executive.fold_judge import FoldLine, apply_fold, ideal_folded_xy, judge_fold, towel_fold_lines, tshirt_fold_lines
from kinematics.errors import ConfigError
from sim.coverage import covered_area_m2
from sim.garments import TowelSpec, TShirtSpec, make_mesh


def _judge(mesh, nodes):
    return judge_fold(nodes, mesh.vertices_m, mesh.triangles, mesh.keypoints, mesh.kind, covered_area_m2)


def _lift(xy, z=0.0):
    return np.column_stack([xy, np.full(len(xy), z)])


def test_reflection_is_an_isometry_of_the_folded_side():
    xy = np.array([[1.0, 1.0], [1.0, -1.0], [-2.0, 0.5]])
    out = apply_fold(xy, FoldLine((0.0, 0.0), (1.0, 0.0), side=-1))
    assert np.allclose(out, [[1.0, 1.0], [1.0, 1.0], [-2.0, 0.5]])


@pytest.mark.parametrize("spec", [TowelSpec(), TShirtSpec()])
def test_ideal_fold_moved_on_the_table_succeeds(spec):
    mesh = make_mesh(spec)
    lines = {"towel": towel_fold_lines, "tshirt": tshirt_fold_lines}[mesh.kind]
    ideal = ideal_folded_xy(mesh.vertices_m, lines(mesh.vertices_m[:, :2], mesh.keypoints)[-1])
    a = 0.7
    r = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    moved = ideal @ r.T + [0.05, -0.03]
    v = _judge(mesh, _lift(moved, 0.01))
    assert v.success, v.reason
    assert v.mean_distance_m < 1e-6
    assert v.area_ratio == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize("spec", [TowelSpec(), TShirtSpec()])
def test_flat_and_half_folded_cloth_fail(spec):
    mesh = make_mesh(spec)
    flat = _judge(mesh, mesh.vertices_m)
    assert not flat.success and flat.area_ratio > 1.5
    lines = {"towel": towel_fold_lines, "tshirt": tshirt_fold_lines}[mesh.kind]
    first_only = ideal_folded_xy(mesh.vertices_m, lines(mesh.vertices_m[:, :2], mesh.keypoints)[0][:1])
    assert not _judge(mesh, _lift(first_only)).success


def test_tshirt_sleeve_fold_puts_cuff_on_the_body():
    mesh = make_mesh(TShirtSpec())
    xy = mesh.vertices_m[:, :2]
    folds = tshirt_fold_lines(xy, mesh.keypoints)[0]
    after = ideal_folded_xy(mesh.vertices_m, folds[:2])
    waist_x = abs(xy[mesh.keypoints["right_waist"], 0])
    for side in ("left", "right"):
        assert abs(after[mesh.keypoints[f"{side}_sleeve"], 0]) < waist_x


def test_diverged_nodes_are_refused():
    mesh = make_mesh(TowelSpec())
    bad = mesh.vertices_m.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ConfigError, match="NaN"):
        _judge(mesh, bad)


@pytest.mark.parametrize("axis", ["corner2", "corner4"])
def test_towel_strip_fold_is_accepted(axis):
    """Half along one axis, then half again along the same axis (the two-arm heuristic's strip)."""
    mesh = make_mesh(TowelSpec())
    xy = mesh.vertices_m[:, :2].copy()
    c1 = xy[mesh.keypoints["corner1"]]
    d = xy[mesh.keypoints[axis]] - c1
    n = np.array([-d[1], d[0]]) / np.linalg.norm(d)  # normal to the fold lines
    t = (xy - xy.mean(axis=0)) @ n  # signed coordinate across the fold lines
    half = np.abs(t).max()
    t1 = -np.abs(t)  # first fold: + half onto - half, t in [-half, 0]
    t2 = -half / 2 - np.abs(t1 + half / 2)  # second fold about -half/2
    folded = xy + (t2 - t)[:, None] * n
    v = _judge(mesh, _lift(folded))
    assert v.success, v.reason
    assert v.area_ratio == pytest.approx(1.0, abs=0.05)
