import numpy as np
import pytest

from kinematics.dls import DlsIK
from kinematics.dual_arm import DualArm
from kinematics.errors import ConfigError
from sim.garments import (TOWEL_KEYPOINTS, TSHIRT_KEYPOINTS, TowelSpec, TShirtSpec, make_mesh,
                          tshirt_outline)


def _shoelace(pts):
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_towel_grid_area_corners_and_size():
    m = make_mesh(TowelSpec(width_m=0.5, height_m=0.4, edge_m=0.025))
    assert m.n_nodes == 21 * 17
    assert m.flat_area_m2 == pytest.approx(0.2, rel=1e-9)
    assert set(m.keypoints) == set(TOWEL_KEYPOINTS)
    xy = {k: m.vertices_m[i, :2] for k, i in m.keypoints.items()}
    np.testing.assert_allclose(xy["corner1"], [-0.25, 0.2])   # image top-left (world +y is image up)
    np.testing.assert_allclose(xy["corner2"], [0.25, 0.2])
    np.testing.assert_allclose(xy["corner3"], [0.25, -0.2])
    np.testing.assert_allclose(xy["corner4"], [-0.25, -0.2])


def test_tshirt_mesh_matches_its_outline():
    spec = TShirtSpec()
    m = make_mesh(spec)
    outline, kp = tshirt_outline(spec)
    assert m.flat_area_m2 == pytest.approx(_shoelace(outline), rel=1e-6)
    assert set(m.keypoints) == set(TSHIRT_KEYPOINTS)
    for name, i in m.keypoints.items():
        np.testing.assert_allclose(m.vertices_m[i, :2], kp[name], atol=1e-9)
    # Mirror symmetric, sleeves below the shoulders, left on the image-left (-x) side.
    v = {k: m.vertices_m[i] for k, i in m.keypoints.items()}
    assert v["left_shoulder"][0] == pytest.approx(-v["right_shoulder"][0])
    assert v["left_sleeve"][0] < v["left_shoulder"][0] < 0
    assert v["right_sleeve"][1] < v["right_shoulder"][1]
    assert np.all(m.vertices_m[:, 2] == 0)
    assert 200 < m.n_nodes < 600


def test_triangles_are_counter_clockwise_and_non_degenerate():
    for spec in (TowelSpec(), TShirtSpec()):
        m = make_mesh(spec)
        a, b, c = (m.vertices_m[m.triangles[:, k], :2] for k in range(3))
        cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
        assert np.all(cross > 1e-3 * spec.edge_m ** 2)


def test_finer_spec_gives_more_nodes_same_area():
    coarse, fine = make_mesh(TShirtSpec(edge_m=0.04)), make_mesh(TShirtSpec(edge_m=0.02))
    assert fine.n_nodes > 3 * coarse.n_nodes
    assert fine.flat_area_m2 == pytest.approx(coarse.flat_area_m2, rel=1e-6)


@pytest.mark.parametrize("spec", [TowelSpec(), TShirtSpec()], ids=["towel", "tshirt"])
def test_every_flat_keypoint_is_reachable_top_down_by_an_arm(spec):
    da = DualArm()
    ik = DlsIK(da)
    m = make_mesh(spec)
    for name, i in m.keypoints.items():
        p = m.vertices_m[i] + [0, 0, 0.005]
        ok = [ik.solve(arm, da.grasp_pose(arm, p)).success for arm in ("left", "right")]
        assert any(ok), f"{spec.kind} keypoint {name} at {p} is out of reach"


@pytest.mark.parametrize("bad", [dict(width_m=-0.1), dict(edge_m=0.0), dict(edge_m=0.3), dict(rgba=(1, 0, 0))])
def test_bad_towel_spec_raises_config_error(bad):
    with pytest.raises(ConfigError):
        TowelSpec(**bad)


@pytest.mark.parametrize("bad", [dict(sleeve_angle_deg=95), dict(edge_m=0.08), dict(neck_width_m=0.5),
                                 dict(sleeve_angle_deg=0, sleeve_width_m=0.3, body_length_m=0.2)])
def test_bad_tshirt_spec_raises_config_error(bad):
    with pytest.raises(ConfigError):
        make_mesh(TShirtSpec(**bad))


def test_make_mesh_rejects_other_types():
    with pytest.raises(ConfigError):
        make_mesh("towel")
