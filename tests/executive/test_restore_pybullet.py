"""The restore in pybullet: a sleeve folded over a flat shirt's body, one action the policy chooses."""
import json

import pytest

from executive.run import main


@pytest.mark.slow
def test_a_sleeve_folded_over_the_body_is_carried_out_by_the_policys_restore(tmp_path):
    # Development seed 2004 of sleeve_over: the right sleeve lies over the body and the detector
    # does not see its cuff, so the gate stays shut at coverage 0.91. The restore finds the flap on
    # the registered outline and drags it out with the body pinned (0.909 -> 0.967 measured,
    # docs/results/tshirt-sleeve-over-restore-ab).
    out = tmp_path / "restore"
    rc = main(["--tree", "unfold", "--fabric", "tshirt", "--init", "sleeve_over", "--seed", "2004",
               "--max-actions", "1", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    (first,) = [r for r in summary["action_log"] if r["executed"]]
    assert first["source"] == "restore" and first["primitive"] == "pick_drag"
    assert summary["coverage_final"] - summary["coverage_initial"] >= 0.03
    assert rc in (0, 1)
