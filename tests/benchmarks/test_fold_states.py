import json

import numpy as np
import pytest

from benchmarks import fold_states
from benchmarks.fold_states import FoldState, UsageError, census_gate_states, main, render, states_in


def _state(path):
    np.savez(path, nodes_m=np.zeros((4, 3)), flat_nodes_m=np.zeros((4, 3)))


def test_states_take_their_seed_from_the_name(tmp_path):
    _state(tmp_path / "long-partial-2004.npz")
    _state(tmp_path / "census-2011.npz")
    assert [(s.name, s.seed) for s in states_in(tmp_path)] == [("census-2011", 2011), ("long-partial-2004", 2004)]
    _state(tmp_path / "no-seed.npz")
    with pytest.raises(UsageError, match="no-seed.npz"):
        states_in(tmp_path)


def test_census_states_are_where_the_gate_opened(tmp_path):
    """Observation 01 is the initial one and each unfold action adds one, so an episode that folded
    after 8 unfold actions opened its gate on cloth_09; an episode that never folded gives none."""
    for seed, unfold, fold in ((2011, 8, 2), (2012, 20, 0)):
        trial = tmp_path / "trials" / "multi" / f"seed-{seed}"
        trial.mkdir(parents=True)
        (trial / "summary.json").write_text(json.dumps({"seed": seed, "unfold_actions": unfold, "fold_actions": fold}))
        for k in range(1, unfold + 3):
            _state(trial / f"cloth_{k:02d}.npz")
    got = census_gate_states(tmp_path)
    assert [(s.name, s.seed, s.path.name) for s in got] == [("census-2011", 2011, "cloth_09.npz")]


def test_bad_usage_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["--out", str(tmp_path / "o")]) == 2
    assert "give --states" in capsys.readouterr().err
    _state(tmp_path / "eval-9003.npz")
    assert main(["--states", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "9003" in err and "development" in err and len(err.strip().splitlines()) == 1


def test_results_name_each_state_and_the_count(tmp_path, monkeypatch):
    """The runs themselves are executive.run episodes; here each returns a verdict, and the record
    must carry them and the provenance."""
    _state(tmp_path / "long-partial-2004.npz")
    _state(tmp_path / "short-partial-2005.npz")

    def fake_run(state: FoldState, carry, out):
        ok = state.seed == 2005
        return fold_states.FoldStateResult(state.name, state.seed, 0.95, ok, 1.02 if ok else 1.2, 2.0,
                                           "" if ok else "area 1.20 x ideal (tolerance 10%)", 2)

    monkeypatch.setattr(fold_states, "run_state", fake_run)
    out = tmp_path / "out"
    assert main(["--states", str(tmp_path), "--carry", "corners", "--out", str(out)]) == 0
    data = json.loads((out / "results.json").read_text())
    assert data["summary"] == {"folded": 1, "trials": 2}
    assert data["meta"]["config"]["towel_fold"]["carry"] == "corners"
    assert data["meta"]["seed_split"] == "development"
    md = render(data)
    assert "Folded: 1 of 2." in md and "| long-partial-2004 | 2004 | 0.950 | no | 1.20 |" in md
