"""``executive.run --rerun FILE.rrd``: the recording read back with rerun-sdk's own reader, and the
bad inputs that must stop the run with one line and exit 2 before the cell is built."""
import json
import math
import sys

import numpy as np
import pytest

from fake_services import FakeWorld, fake_services, moving_services
from executive.rerun_log import grasp_shapes
from executive.run import main
from skills.params import FoldParams, LineGraspParams, PickPlaceParams

TOWEL_UV = {"corner1": (12.0, 14.0), "corner2": (52.0, 14.0), "corner3": (52.0, 34.0), "corner4": (12.0, 34.0)}
OVERHEAD = "/world/cameras/overhead"
# What every recorded episode holds, whatever its tree.
EXPECTED = (f"{OVERHEAD}/rgb", f"{OVERHEAD}/depth", f"{OVERHEAD}/mask", f"{OVERHEAD}/keypoints",
            f"{OVERHEAD}/grasps/chosen", "/world/cameras/front/rgb", "/joints/left", "/joints/right",
            "/world/arms/left/tool_path", "/world/arms/right/tool_path", "/plots/coverage", "/tree/status",
            "/tree/attempts")


def read_recording(path) -> dict[str, dict[str, list]]:
    """Entity path -> column name -> its non-null values in the order they were logged, over the
    rows on the ``sim_time`` timeline (``sim_time`` itself in nanoseconds); static rows are left out.
    The file's chunks come in no particular order, and a chunk may hold rows of several archetypes
    (a ``Clear`` beside ``Points2D``), each leaving the other's columns null."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    rows: dict[str, list[dict]] = {}
    for chunk in RrdReader(path).stream():
        if "sim_time" not in chunk.timeline_names:
            continue
        batch = chunk.to_record_batch()
        columns = {name: (batch.column(name).cast(pa.int64()) if name == "sim_time" else batch.column(name)).to_pylist()
                   for name in batch.schema.names if name != "log_time"}
        rows.setdefault(chunk.entity_path, []).extend(
            {name: values[i] for name, values in columns.items()} for i in range(batch.num_rows))
    out: dict[str, dict[str, list]] = {}
    for entity, entity_rows in rows.items():
        # Row ids are time-ordered (TUIDs): their bytes sort as they were logged.
        entity_rows.sort(key=lambda r: r["rerun.controls.RowId"])
        columns = out.setdefault(entity, {})
        for row in entity_rows:
            for name, value in row.items():
                if value is not None and name != "rerun.controls.RowId":
                    columns.setdefault(name, []).append(value)
    return out


def texts(recording, entity) -> list[str]:
    return [t for row in recording[entity]["TextLog:text"] for t in row]


def scalars(recording, entity) -> list:
    return [row for row in recording[entity]["Scalars:scalars"]]


@pytest.mark.slow
def test_real_dry_run_writes_a_recording_with_every_stream(tmp_path, capsys):
    out, rrd = tmp_path / "run", tmp_path / "rec" / "episode.rrd"  # its folder is created
    rc = main(["--tree", "fold_towel", "--init", "flat", "--max-actions", "1", "--out", str(out),
               "--rerun", str(rrd)])
    assert rc in (0, 1), capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["actions"] == 1
    rec = read_recording(rrd)
    for entity in EXPECTED:
        assert entity in rec, (entity, sorted(rec))
    # Eq. 1 per observation, then the final measurement: the summary's first and last values.
    coverage = [row[0] for row in scalars(rec, "/plots/coverage")]
    assert coverage[0] == pytest.approx(summary["coverage_initial"])
    assert coverage[-1] == pytest.approx(summary["coverage_final"])
    labels = {name for row in rec[f"{OVERHEAD}/keypoints"]["Points2D:labels"] for name in row}
    assert {"corner1", "corner2", "corner3", "corner4"} <= {name.split(" ")[0] for name in labels}
    # Seven named joints a row, on the simulated clock: the fold moves the arms for seconds.
    joints = scalars(rec, "/joints/left")
    assert len(joints) > 30 and all(len(q) == 7 for q in joints)
    times = rec["/joints/left"]["sim_time"]
    span_s = (times[-1] - times[0]) / 1e9
    # The backend's clock, not the wall's: the dry-run simulates slower than real time.
    assert times == sorted(times) and 1.0 < span_s <= summary["backend_time_s"] < summary["wall_time_s"]
    assert np.ptp(np.asarray(joints), axis=0).max() > 0.1
    # The fold's tool path goes out to the towel's corner and back to the park pose.
    path = np.asarray(rec["/world/arms/left/tool_path"]["LineStrips3D:strips"][-1][0])
    assert path.shape[1] == 3 and np.linalg.norm(path - path[0], axis=1).max() > 0.1
    status = texts(rec, "/tree/status")
    assert "fold_towel: RUNNING" in status and status[-1] == f"fold_towel: {summary['status']}"
    attempts = texts(rec, "/tree/attempts")
    assert len(attempts) == summary["attempts"] and attempts[0].startswith("action 1 [fold] fold picks_px=")
    depth = rec[f"{OVERHEAD}/depth"]["DepthImage:meter"]
    assert depth and depth[0] == [1.0]


def _fake_episode(tmp_path, name, extra=()):
    world = FakeWorld(fabric="towel", coverage=0.3, uv=dict(TOWEL_UV))
    lines = []
    out = tmp_path / name
    rc = main(["--tree", "fold_towel", "--init", "mild", "--out", str(out), *extra],
              services=moving_services(world, lines=lines))
    return rc, out, lines


def test_unfold_candidates_and_chosen_grasps_are_recorded_on_the_image(tmp_path):
    rrd = tmp_path / "fake.rrd"
    rc, out, _ = _fake_episode(tmp_path, "run", ["--rerun", str(rrd)])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    rec = read_recording(rrd)
    for entity in EXPECTED + (f"{OVERHEAD}/grasps/candidates",):
        assert entity in rec, (entity, sorted(rec))
    first = summary["action_log"][0]
    assert first["phase"] == "unfold" and first["label"] == "candidate 1/2"
    pick, place = first["params"]["pick_px"], first["params"]["place_px"]
    # The policy's candidates, best first and labelled by rank: the first is the one the attempt took.
    candidates = rec[f"{OVERHEAD}/grasps/candidates"]
    assert candidates["Points2D:positions"][0][0] == pick and len(candidates["Points2D:positions"][0]) == 2
    assert candidates["Points2D:labels"][0][0].startswith(f"1: {first['primitive']}")
    chosen = rec[f"{OVERHEAD}/grasps/chosen"]
    assert len(chosen["Points2D:labels"]) == summary["attempts"]
    assert chosen["Points2D:labels"][0] == [f"{first['primitive']} candidate 1/2"]
    assert chosen["Points2D:positions"][0] == [pick] and chosen["LineStrips2D:strips"][0] == [[pick, place]]
    last = summary["action_log"][-1]["params"]  # the fold's two picks, each to its place
    assert chosen["Points2D:positions"][-1] == last["picks_px"]
    assert len(texts(rec, "/tree/attempts")) == summary["attempts"]
    assert texts(rec, "/tree/status")[-1] == "fold_towel: SUCCESS"


def test_recording_leaves_the_episode_as_it_was(tmp_path):
    rc_plain, plain, lines_plain = _fake_episode(tmp_path, "plain")
    rc_rec, recorded, lines_rec = _fake_episode(tmp_path, "recorded", ["--rerun", str(tmp_path / "r.rrd")])
    assert rc_plain == rc_rec == 0
    assert lines_plain[1:-1] == lines_rec[1:-1]  # every action line; the summary line has wall times
    a, b = (json.loads((d / "summary.json").read_text()) for d in (plain, recorded))
    assert a["action_log"] == b["action_log"] and a["coverage_final"] == b["coverage_final"]


def test_without_rerun_rerun_sdk_is_never_imported(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)  # any `import rerun` now raises ImportError
    rc, out, _ = _fake_episode(tmp_path, "run")
    assert rc == 0 and (out / "summary.json").exists()
    assert not list(tmp_path.rglob("*.rrd"))


def _cell_never_built(options, perception):
    raise AssertionError("the cell was built before --rerun was checked")


@pytest.mark.parametrize("target,words", [
    ("episode.txt", ["must name a .rrd file"]),
    ("a-folder.rrd", ["is a folder"]),
    ("a-file/episode.rrd", ["a-file", "is a file, not a folder"]),
    ("a-file/deeper/episode.rrd", ["folder cannot be created"]),
])
def test_bad_rerun_path_is_one_line_and_exit_2(target, words, tmp_path, capsys):
    (tmp_path / "a-folder.rrd").mkdir()
    (tmp_path / "a-file").write_text("not a folder")
    path = tmp_path / target
    from dataclasses import replace
    services = replace(fake_services(FakeWorld(fabric="towel", uv=dict(TOWEL_UV))), cell=_cell_never_built)
    rc = main(["--tree", "fold_towel", "--out", str(tmp_path / "o"), "--rerun", str(path)], services=services)
    assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: --rerun ") and str(path) in err, err
    for w in words:
        assert w in err


def test_rerun_sdk_not_installed_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)
    from dataclasses import replace
    services = replace(fake_services(FakeWorld(fabric="towel", uv=dict(TOWEL_UV))), cell=_cell_never_built)
    rc = main(["--tree", "fold_towel", "--out", str(tmp_path / "o"), "--rerun", str(tmp_path / "e.rrd")],
              services=services)
    assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "rerun-sdk" in err and "not installed" in err and "[rerun]" in err, err
    assert not (tmp_path / "e.rrd").exists()


def test_grasp_shapes_follow_the_skill_parameters():
    c, w = (30.0, 20.0), 10.0
    points, strips = grasp_shapes(LineGraspParams(c, 0.0, w, drag_to_px=(50.0, 20.0)), 64, 48)
    assert points == [[25.0, 20.0], [35.0, 20.0]]
    assert strips == [[[25.0, 20.0], [35.0, 20.0]], [[35.0, 20.0], [50.0, 20.0]]]  # the second grasp is dragged
    # No width: the grasps are the mask's extremes on the line, so the line is drawn across the image.
    points, strips = grasp_shapes(LineGraspParams(c, math.pi / 2), 64, 48)
    assert points == [[30.0, 20.0]] and len(strips) == 1
    (u0, v0), (u1, v1) = strips[0]
    assert u0 == u1 == 30 and {v0, v1} <= {0, 47, 48} and abs(v1 - v0) >= 47
    assert grasp_shapes(PickPlaceParams((1.0, 2.0), (3.0, 4.0)), 64, 48) == ([[1.0, 2.0]], [[[1.0, 2.0], [3.0, 4.0]]])
    points, strips = grasp_shapes(FoldParams(((1.0, 1.0), (2.0, 2.0)), ((5.0, 5.0), (6.0, 6.0))), 64, 48)
    assert points == [[1.0, 1.0], [2.0, 2.0]] and strips[1] == [[2.0, 2.0], [6.0, 6.0]]
