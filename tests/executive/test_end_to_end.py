"""The one real dry-run in CI: fold_towel from ``mild`` in pybullet with a small action budget."""
import json
from dataclasses import replace

import pytest

from executive.run import default_services, main


@pytest.mark.slow
def test_fold_towel_from_mild_dry_run(tmp_path):
    real = default_services()
    measured = {}

    def cell_with_final_check(options, perception):
        cell = real.cell(options, perception)
        close = cell.close

        def measure_then_close():
            # Independently re-measure Eq. 1 on the final world before it is torn down.
            frame = cell.backend.capture("overhead")
            measured["camera"] = cell.setup_kwargs["coverage"].coverage(perception.masker.mask(frame))
            measured["mesh"] = cell.ground_truth_coverage()
            close()

        cell.close = measure_then_close
        return cell

    lines = []
    services = replace(real, cell=cell_with_final_check, emit=lines.append)
    out = tmp_path / "e2e"
    rc = main(["--tree", "fold_towel", "--init", "mild", "--seed", "0", "--max-actions", "4", "--out", str(out)],
              services=services)
    assert rc in (0, 1), lines
    for name in ("tree.txt", "tree.dot", "trace.jsonl", "summary.json", "coverage.png", "overhead_00_initial.png"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["coverage_final"] == pytest.approx(measured["camera"], abs=1e-9)
    # The camera estimate tracks the simulator's mesh coverage (not a constant or a stale value).
    assert summary["mesh_coverage_final"] == pytest.approx(measured["mesh"], abs=1e-9)
    assert abs(summary["coverage_final"] - summary["mesh_coverage_final"]) < 0.12
    assert summary["actions"] <= 4 and summary["attempts"] == len(summary["action_log"])
    for row in summary["action_log"]:
        assert (out / row["image"]).exists()
    assert (rc == 0) == (summary["status"] == "SUCCESS")
    # The motion monitor checked every executed control step and found nothing.
    monitor = summary["motion_monitor"]
    assert monitor["mode"] == "enforce" and monitor["steps_checked"] > 100 and monitor["violations"] == 0
