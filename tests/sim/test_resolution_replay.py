"""The resolution benchmark's fork: the fling episode's pick & place replayed from saved cloth."""
import numpy as np
import pytest

from benchmarks.sim import fitted_flat_position_m, fork_file, parse_fork_file, replay_pick_place, run_replay
from kinematics.errors import ConfigError, FabricFoldError
from sim.garments import TowelSpec, make_mesh
from sim.world import WorldConfig


def test_fork_file_name_round_trips_kind_scale_and_seed(tmp_path):
    f = fork_file(tmp_path, "towel", 0.0125, 3)
    kind, scale, seed = parse_fork_file(f)
    assert (kind, seed) == ("towel", 3) and scale == pytest.approx(0.5)


@pytest.mark.parametrize("name", ["towel_seed3.npy", "sock_edge12.50mm_seed3.npy", "towel_edgeXmm_seed1.npy"])
def test_a_foreign_file_name_is_a_clear_error(tmp_path, name):
    with pytest.raises(FabricFoldError, match="saved fling state"):
        parse_fork_file(tmp_path / name)


def test_replay_of_an_empty_directory_is_a_clear_error(tmp_path):
    with pytest.raises(FabricFoldError, match="no saved fling states"):
        run_replay(tmp_path)


@pytest.mark.slow
def test_replayed_pick_place_on_the_flat_towel_catches_one_small_patch_and_lays_it_back():
    flat = np.asarray(make_mesh(TowelSpec()).vertices_m, dtype=float)
    r = replay_pick_place(WorldConfig(garment=TowelSpec()), flat)
    # the 2 cm pinch on the 2.5 cm mesh: the corner node topped up with its two edge neighbours
    assert r.caught_nodes == 3 and r.caught_rest_spread_m == pytest.approx(0.025, abs=1e-6)
    assert r.coverage_before > 0.99
    assert r.coverage_lifted < r.coverage_before - 0.005  # the corner really was lifted
    assert r.coverage_final > 0.97


def test_fitted_flat_position_follows_a_shifted_and_turned_cloth():
    flat = np.asarray(make_mesh(TowelSpec()).vertices_m, dtype=float)
    yaw = np.radians(10.0)
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    now = flat.copy()
    now[:, :2] = flat[:, :2] @ rot.T + [0.01, 0.03]
    node = make_mesh(TowelSpec()).keypoints["corner2"]
    np.testing.assert_allclose(fitted_flat_position_m(now, flat, node)[:2], now[node, :2], atol=1e-9)
    # the corner alone displaced (a curl) does not move where it belongs
    curled = now.copy()
    curled[node, :2] -= 0.03
    assert np.linalg.norm(fitted_flat_position_m(curled, flat, node)[:2] - now[node, :2]) < 1e-3


def test_an_unknown_place_goal_is_a_config_error():
    flat = np.asarray(make_mesh(TowelSpec()).vertices_m, dtype=float)
    with pytest.raises(ConfigError, match="place_goal"):
        replay_pick_place(WorldConfig(garment=TowelSpec()), flat, place_goal="nearest")
