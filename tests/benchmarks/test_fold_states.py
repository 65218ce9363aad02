import json
from pathlib import Path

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
    # An extra observation (a retry) shifts the count: the state after it is not the fold's start.
    moved = tmp_path / "trials" / "multi" / "seed-2011" / "cloth_10.npz"
    np.savez(moved, nodes_m=np.ones((4, 3)), flat_nodes_m=np.zeros((4, 3)))
    assert census_gate_states(tmp_path) == []


def test_a_state_runs_as_its_own_episode_and_its_verdict_is_read(tmp_path, monkeypatch):
    """run_state's command line and how it reads the episode's summary (the episode itself is
    executive.run's, tested there); an episode that wrote no summary is a miss that says so."""
    calls = []

    def fake_run(cmd, **kwargs):
        calls.append(cmd)
        out = Path(cmd[cmd.index("--out") + 1])
        if "2004" in cmd[cmd.index("--seed") + 1]:
            out.mkdir(parents=True)
            (out / "summary.json").write_text(json.dumps({
                "folded": False, "coverage_after_unfold": 0.93, "fold_actions": 2,
                "fold_verdict": {"area_ratio": 1.19, "mean_distance_m": 0.024, "reason": "area 1.19 x ideal"}}))

    monkeypatch.setattr(fold_states.subprocess, "run", fake_run)
    state = FoldState("long-partial-2004", tmp_path / "long-partial-2004.npz", 2004)
    r = fold_states.run_state(state, "corners", tmp_path / "out")
    cmd = calls[0]
    assert cmd[1:5] == ["-m", "executive.run", "--tree", "fold_towel"]
    assert cmd[cmd.index("--init-file") + 1] == str(state.path) and cmd[cmd.index("--fold-carry") + 1] == "corners"
    assert (r.folded, r.area_ratio, r.mean_distance_cm, r.reason, r.coverage_start, r.fold_actions) == \
        (False, 1.19, pytest.approx(2.4), "area 1.19 x ideal", 0.93, 2)
    none = fold_states.run_state(FoldState("x-2005", tmp_path / "x-2005.npz", 2005), "longer", tmp_path / "out")
    assert not none.folded and none.reason == "no summary written"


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
