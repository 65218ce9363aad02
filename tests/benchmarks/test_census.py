"""benchmarks.census: one cause per episode that did not end folded, from summaries and final nodes."""
import json

import numpy as np

from benchmarks.census import CensusConfig, census, classify, main, shape_cause


def _summary(**kw):
    base = {"folded": False, "coverage_final": 0.6, "failure_reason": "action budget spent", "fabric": "towel",
            "fold_sequence_completed": False, "fold_actions": 0, "action_log": []}
    return {**base, **kw}


def _towel_nodes():
    xs, ys = np.meshgrid(np.linspace(-0.25, 0.25, 21), np.linspace(-0.2, 0.2, 17))
    return np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])


def test_causes_from_the_summary(tmp_path):
    cfg = CensusConfig()
    assert classify(_summary(folded=True), tmp_path, cfg) is None
    assert classify(_summary(coverage_final=None), tmp_path, cfg) == "simulator failure"
    assert classify(_summary(failure_reason="backend: ClothUnstable"), tmp_path, cfg) == "simulator failure"
    assert classify(_summary(fold_sequence_completed=True), tmp_path, cfg) == "fold judged a miss"
    assert classify(_summary(fold_actions=1), tmp_path, cfg) == "fold step failed"
    assert classify(_summary(coverage_final=0.92), tmp_path, cfg) == "gate shut on an undetected keypoint"
    assert classify(_summary(coverage_final=0.85, fabric="tshirt"), tmp_path, cfg) == "gate shut on an undetected keypoint"
    barred = {"provenance": {"config": {"unfold": {"policy": {"s2": 0.8}, "flat_gate": {"min_coverage": {"towel": 0.9}}}}}}
    assert classify(_summary(coverage_final=0.85, **barred), tmp_path, cfg) == "other"  # below the towel's bar
    flings = [{"executed": True, "phase": "unfold", "primitive": "fling"}] * 3
    assert classify(_summary(action_log=flings), tmp_path, cfg) == "budget spent in flings"
    assert classify(_summary(), tmp_path, cfg) == "other"


def test_a_towel_corner_folded_under_is_found_in_the_final_nodes():
    flat = _towel_nodes()
    now = flat.copy()
    corner = np.linalg.norm(flat[:, :2] - [0.25, 0.2], axis=1) < 0.07
    now[corner, :2] = [0.25, 0.2] - (flat[corner, :2] - [0.25, 0.2]) * [1, 1] * 1.0 - 0.1  # folded in
    assert shape_cause("towel", now, flat, CensusConfig()) == "corner turned under"
    assert shape_cause("towel", flat, flat, CensusConfig()) is None


def test_census_counts_and_renders(tmp_path, capsys):
    d = tmp_path / "trials" / "multi"
    for seed, s in ((2000, _summary(folded=True)), (2001, _summary(coverage_final=0.95))):
        (d / f"seed-{seed}").mkdir(parents=True)
        (d / f"seed-{seed}" / "summary.json").write_text(json.dumps(s))
    result = census([(2000, d / "seed-2000"), (2001, d / "seed-2001"), (2002, d / "seed-2002")], CensusConfig())
    assert result["folded"] == [2000] and result["failed_to_run"] == [2002]
    assert result["causes"]["gate shut on an undetected keypoint"] == [2001]
    assert main(["--fabric", "towel", "--seeds", "3", "--classify-only", "--out", str(tmp_path)]) == 0
    written = (tmp_path / "census.md").read_text()
    assert main(["--render", str(tmp_path / "census.json")]) == 0
    assert (tmp_path / "census.md").read_text() == written
