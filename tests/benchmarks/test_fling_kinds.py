import json

from benchmarks.fling_kinds import EXIT_USAGE, main


def _episode(folder, seed, rows, fabric="towel"):
    d = folder / f"seed-{seed}"
    d.mkdir(parents=True)
    log = [{"index": i + 1, "executed": True, "phase": phase, "primitive": p, "params": params,
            "coverage_before": b, "coverage_after": a} for i, (phase, p, params, b, a) in enumerate(rows)]
    (d / "summary.json").write_text(json.dumps({"seed": seed, "fabric": fabric, "action_log": log,
                                                "provenance": {"commit": "abc1234def"}}))


EDGE, LINE = {"width_px": 240.0}, {"width_px": None}


def test_actions_are_counted_by_kind_and_starting_band(tmp_path, capsys):
    runs = tmp_path / "census"
    _episode(runs, 2010, [("unfold", "fling", LINE, 0.15, 0.62), ("unfold", "fling", LINE, 0.65, 0.50),
                          ("unfold", "fling", EDGE, 0.50, 0.70), ("unfold", "pick_place", {}, 0.70, 0.72),
                          ("fold", "fold", {}, 0.95, 0.5)])
    _episode(runs, 2011, [("unfold", "fling", LINE, 0.70, 0.60)])
    _episode(runs, 2012, [("unfold", "fling", LINE, 0.70, 0.60)], fabric="tshirt")
    assert main([str(runs), "--out", str(tmp_path / "out")]) == 0
    data = json.loads((tmp_path / "out" / "results.json").read_text())
    cells = {(c["kind"], c["band"]): c for c in data["cells"]}
    line = cells[("centre-line fling", "0.6-0.8")]
    assert line["actions"] == 2 and line["worse"] == 2
    assert abs(line["mean_gain"] - (-0.125)) < 1e-9
    assert cells[("edge fling", "0.3-0.6")]["actions"] == 1
    assert cells[("pick & place", "0.6-0.8")]["mean_gain"] == 0.02
    assert not any(k == "fold" for k, _ in cells) and data["episodes"] == 2
    assert data["inputs"] == [{"folder": "census", "episodes": 2, "commits": ["abc1234def"]}]
    md = (tmp_path / "out" / "results.md").read_text()
    assert "| centre-line fling | 0.6-0.8 | 2 |" in md and "`abc1234`" in md


def test_evaluation_seeds_and_empty_folders_are_refused(tmp_path, capsys):
    runs = tmp_path / "eval"
    _episode(runs, 9003, [("unfold", "fling", LINE, 0.65, 0.50)])
    assert main([str(runs), "--out", str(tmp_path / "out")]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "9003" in err and "development" in err
    (tmp_path / "empty").mkdir()
    assert main([str(tmp_path / "empty"), "--out", str(tmp_path / "out")]) == EXIT_USAGE
    assert main([str(tmp_path / "missing"), "--out", str(tmp_path / "out")]) == EXIT_USAGE
    assert not (tmp_path / "out").exists()
