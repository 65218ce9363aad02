"""benchmarks.faults: the campaign counts an off-view fault's response, and results.md is written
from results.json alone (the shipped record too)."""
import json
from pathlib import Path

from benchmarks import faults
from executive.faults import FaultType

RECORD = Path(__file__).resolve().parents[2] / "docs" / "results" / "faults"


def test_every_fault_type_has_a_signature_and_a_response():
    assert set(faults.SIGNATURES) == set(FaultType)
    assert {r.split(":")[0][2:] for r in faults.RESPONSES} == {k.value for k in FaultType}


def test_off_view_episodes_are_injected_recovered_and_detected_and_the_md_regenerates(tmp_path, capsys):
    assert faults.main(["--episodes", "2", "--types", "off_view", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["rows"]["off_view"] == {"injected": 2, "recovered": 2, "clean_end": 2, "crashed": 0, "hung": 0,
                                        "detected": 2, "episodes": 2}
    assert all(r["view_cuts"] and not r["not_injectable"] for r in data["runs"])
    written = (tmp_path / "results.md").read_bytes()
    assert b"| off_view | 2 | 2 | 2 | 2 | 0 | 0 | 2 | 100% |" in written
    (tmp_path / "results.md").write_text("edited by hand")
    assert faults.main(["--render", str(tmp_path / "results.json")]) == 0
    assert (tmp_path / "results.md").read_bytes() == written


def test_the_shipped_record_regenerates_byte_identically():
    assert faults.render(RECORD / "results.json") == (RECORD / "results.md").read_text()
