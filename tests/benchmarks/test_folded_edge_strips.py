"""benchmarks.folded_edge in pybullet: a towel with a strip folded back along a short edge is
diagnosed from its overhead mask, and the fling by the unfolded short edge opens it."""
import numpy as np
import pytest

from benchmarks.folded_edge import main, run_trial, strip_folded_nodes


def test_strip_folding_mirrors_the_edge_columns_about_the_fold_line():
    xs, ys = np.linspace(-0.25, 0.25, 5), np.linspace(-0.2, 0.2, 3)
    flat = np.array([[x, y, 0.002] for y in ys for x in xs])
    g = strip_folded_nodes(flat, 5, 1, "first", 0.0, (0.0, 0.0)).reshape(3, 5, 3)
    assert np.allclose(g[:, 0, 0], xs[2]) and np.allclose(g[:, 1:, 0], xs[1:])
    g = strip_folded_nodes(flat, 5, 2, "last", 0.0, (0.0, 0.0)).reshape(3, 5, 3)
    # the fold line is the third column from the end (x = 0): the last two land on the first two
    assert np.allclose(g[:, -1, 0], xs[0]) and np.allclose(g[:, -2, 0], xs[1]) and np.allclose(g[:, :3, 0], xs[:3])
    g = strip_folded_nodes(flat, 5, 1, "first", 0.0, (0.0, 0.0), along="long").reshape(3, 5, 3)
    assert np.allclose(g[0, :, 1], ys[2]) and np.allclose(g[1:, :, 1].T, ys[1:])  # the first row onto the last
    assert np.allclose(g[..., 0], flat.reshape(3, 5, 3)[..., 0])


def test_a_partial_strip_is_deep_at_one_end_of_the_edge_and_none_at_the_other():
    xs, ys = np.linspace(-0.25, 0.25, 11), np.linspace(-0.2, 0.2, 11)
    flat = np.array([[x, y, 0.002] for y in ys for x in xs])
    g = strip_folded_nodes(flat, 11, 2, "first", 0.0, (0.0, 0.0), partial_from="first").reshape(11, 11, 3)
    # along the short edge (rows): 2 rows deep over the first fifth, half a row less per row after it
    assert np.allclose(g[:2, 0, 0], xs[4]) and np.allclose(g[:2, 1, 0], xs[3])
    # row 3 is 1.5 rows deep: the fold line at x = -0.175
    assert np.allclose(g[3, 0, 0], -0.1) and np.allclose(g[3, 1, 0], -0.15) and np.allclose(g[3, 2:, 0], xs[2:])
    assert np.allclose(g[6:, :, 0], flat.reshape(11, 11, 3)[6:, :, 0])  # the far end lies as it was
    assert np.allclose(g[..., 1], flat.reshape(11, 11, 3)[..., 1])


@pytest.mark.slow
def test_the_fling_by_the_unfolded_edge_opens_the_strip():
    t = run_trial(2000, edges=("unfolded",))  # a development seed: a two-row strip, coverage 0.90
    assert t.diagnosed and t.shortfall_m == pytest.approx(0.05, abs=0.01)
    assert t.after_unfolded_edge is not None and t.after_unfolded_edge >= t.coverage_before + 0.03
    assert t.after_folded_edge is None  # not run


def test_results_md_regenerates_from_results_json(tmp_path, monkeypatch, capsys):
    import benchmarks.folded_edge as fe

    fake = fe.FoldedEdgeTrial(2000, 2, 0.9, True, 0.048, 0.95, 0.65)
    monkeypatch.setattr(fe, "run_trial", lambda seed, along="short", partial=False: fake)
    assert main(["--seeds", "1", "--out", str(tmp_path)]) == 0
    written = (tmp_path / "results.md").read_bytes()
    assert b"| 2000 | 2 | 0.900 | yes | 0.950 | 0.650 |" in written
    (tmp_path / "results.md").write_text("edited by hand")
    assert main(["--render", str(tmp_path / "results.json")]) == 0
    assert (tmp_path / "results.md").read_bytes() == written


def test_bad_seed_count_is_one_line_and_the_usage_code(capsys):
    assert main(["--seeds", "0"]) == 2
    assert "--seeds must be >= 1" in capsys.readouterr().err


def test_states_only_saves_one_init_file_per_seed_and_flings_nothing(tmp_path, monkeypatch, capsys):
    import benchmarks.folded_edge as fe

    saved = []
    monkeypatch.setattr(fe, "save_strip_state", lambda s, path, along, partial: saved.append((s, path.name)) or 0.93)
    monkeypatch.setattr(fe, "run_trial", lambda *a, **k: pytest.fail("flung"))
    assert main(["--seeds", "2", "--first-seed", "2000", "--edge", "long", "--partial",
                 "--states-only", str(tmp_path)]) == 0
    assert saved == [(2000, "long-partial-2000.npz"), (2001, "long-partial-2001.npz")]
    assert "coverage 0.930" in capsys.readouterr().out
