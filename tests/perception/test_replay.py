import numpy as np
import pytest

from kinematics.errors import ConfigError, PerceptionError
from perception.grasping.replay import GraspSample, ReplayWriter, done_episodes, load_replay, view_to_uint8


def _sample(episode=0, step=0, reward=0.1, primitive="fling", seed_px=3):
    rng = np.random.default_rng(episode * 100 + step)
    return GraspSample(episode=episode, step=step, fabric="towel", seed=1000 + episode, primitive=primitive,
                       rotation=2, scale=1, x_px=seed_px, y_px=5,
                       view=rng.integers(0, 256, (4, 16, 16), dtype=np.uint8),
                       reward=reward, coverage_before=0.3, coverage_after=0.3 + reward, executed=True,
                       skill_success=True, source="random", center_px=(10.5, 20.25), angle_rad=0.3, width_px=80.0)


def test_samples_round_trip_through_the_file(tmp_path):
    w = ReplayWriter(tmp_path, "worker-0")
    written = [_sample(0, s, reward=0.05 * s) for s in range(3)] + [_sample(1, 0, primitive="pick_drag")]
    for s in written:
        w.append(s)
    got = load_replay(tmp_path)
    assert got.truncated_lines == 0 and len(got.samples) == 4
    for a, b in zip(written, got.samples):
        assert np.array_equal(a.view, b.view) and a.view.dtype == b.view.dtype
        assert (a.episode, a.step, a.primitive, a.reward, a.center_px) == (b.episode, b.step, b.primitive, b.reward,
                                                                          b.center_px)


def test_resume_after_an_interrupted_write(tmp_path):
    w = ReplayWriter(tmp_path, "worker-0")
    w.append(_sample(0, 0))
    w.append(_sample(0, 1))
    # a crash in the middle of the third line
    line = _sample(2, 0).to_json()
    with w.path.open("a") as f:
        f.write(line[: len(line) // 2])
    got = load_replay(tmp_path)
    assert len(got.samples) == 2 and got.truncated_lines == 1
    assert done_episodes(tmp_path) == {0}
    # the restarted collector appends after the broken line, which stays skipped
    w2 = ReplayWriter(tmp_path, "worker-0")
    w2.append(_sample(3, 0))
    ReplayWriter(tmp_path, "worker-1").append(_sample(4, 0))
    got = load_replay(tmp_path)
    assert [s.episode for s in got.samples] == [0, 0, 3, 4] and got.truncated_lines == 1
    assert done_episodes(tmp_path) == {0, 3, 4}


def test_bad_samples_and_folders_are_refused(tmp_path):
    with pytest.raises(PerceptionError, match="uint8"):
        GraspSample(**{**_sample().__dict__, "view": np.zeros((4, 16, 16), np.float32)})
    with pytest.raises(PerceptionError, match="outside"):
        GraspSample(**{**_sample().__dict__, "x_px": 16})
    with pytest.raises(PerceptionError, match="finite"):
        GraspSample(**{**_sample().__dict__, "reward": float("nan")})
    with pytest.raises(PerceptionError, match="collect_grasps"):
        load_replay(tmp_path / "missing")
    with pytest.raises(ConfigError):
        ReplayWriter(tmp_path, "../escape")
    assert done_episodes(tmp_path / "missing") == set()


def test_view_quantisation_keeps_values_within_half_a_level():
    v = np.random.default_rng(0).random((4, 8, 8)).astype(np.float32)
    q = view_to_uint8(v)
    assert np.abs(q / 255.0 - v).max() <= 0.5 / 255 + 1e-7
