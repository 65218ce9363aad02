"""executive.html_report on hand-built episode and evaluation folders (no simulation)."""
import json
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote

import cv2
import numpy as np

from executive import html_report
from executive.html_report import main, read_trace, write_report, write_table_report

KEYPOINTS_1 = {"type": "KeypointSet", "fabric": "tshirt", "keypoints": [
    {"type": "Keypoint", "name": "left_shoulder", "uv_px": [20.0, 12.0], "confidence": 0.9, "visible": True},
    {"type": "Keypoint", "name": "left_sleeve", "uv_px": [8.0, 22.0], "confidence": 0.4, "visible": False}]}
KEYPOINTS_2 = {"type": "KeypointSet", "fabric": "tshirt", "keypoints": [
    {"type": "Keypoint", "name": "left_shoulder", "uv_px": [22.0, 14.0], "confidence": 0.9, "visible": True},
    {"type": "Keypoint", "name": "left_sleeve", "uv_px": [14.0, 20.0], "confidence": 0.8, "visible": True}]}
FLING = {"center_px": [32.0, 24.0], "angle_rad": 0.3, "width_px": None, "wrist_rad": 0.0, "drag_to_px": None}
DRAG = {"center_px": [30.0, 20.0], "angle_rad": 0.0, "width_px": 16.0, "wrist_rad": 0.0, "drag_to_px": [50.0, 30.0]}
FOLD = {"picks_px": [[10.0, 10.0], [50.0, 10.0]], "places_px": [[10.0, 35.0], [50.0, 35.0]], "arm": None}


def _row(index, primitive, phase, params, before, after, image, success=True, reason="", source=""):
    return {"index": index, "executed": True, "phase": phase, "primitive": primitive, "label": f"candidate 1/{index}",
            "params": params, "success": success, "reason": reason, "coverage_before": before,
            "coverage_after": after, "duration_s": 2.5, "image": image, "source": source}


def _record(row, observation_index):
    return {"type": "ActionRecord", "index": row["index"], "executed": True, "phase": row["phase"],
            "primitive": row["primitive"], "params": {"type": "X", **row["params"]}, "label": row["label"],
            "coverage_before": row["coverage_before"], "observation_index": observation_index,
            "success": row["success"], "reason": row["reason"], "source": row["source"]}


def make_run_dir(run: Path) -> Path:
    """An episode folder as executive.run leaves it: three actions (a fling, a restore pick & drag,
    a fold step whose after-image is missing), three overhead images, the plot, the ascii tree and a
    trace with one malformed line."""
    run.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    for name in ("overhead_00_initial.png", "overhead_01_fling.png", "overhead_02_pick_drag.png"):
        img = np.full((48, 64, 3), 120, np.uint8)
        img[10:38, 12:52] = rng.integers(0, 255, 3)
        assert cv2.imwrite(str(run / name), img)
    assert cv2.imwrite(str(run / "coverage.png"), np.full((40, 60, 3), 255, np.uint8))
    (run / "tree.txt").write_text("{-} fold_tshirt\n    --> observe\n    --> unfold\n")
    rows = [_row(1, "fling", "unfold", FLING, 0.2, 0.55, "overhead_01_fling.png"),
            _row(2, "pick_drag", "unfold", DRAG, 0.55, 0.71, "overhead_02_pick_drag.png", source="restore"),
            _row(3, "fold", "fold", FOLD, 0.71, 0.42, "overhead_03_fold.png", success=False,
                 reason="grasp slipped")]
    summary = {"tree": "fold_tshirt", "fabric": "tshirt", "init": "mild", "seed": 7, "status": "FAILURE",
               "folded": False, "fold_sequence_completed": False, "fold_verdict": None,
               "failure_reason": "grasp slipped", "coverage_initial": 0.2, "coverage_final": 0.42,
               "coverage_after_unfold": 0.71, "actions": 3, "actions_succeeded": 2, "refused_attempts": 0,
               "config": {"policy": "multi", "s1": 0.65, "s2": 0.8, "max_actions": 20},
               "provenance": {"commit": "0123456789abcdef", "config": {"unfold": {"policy": {"drag_below_ratio": 0.9}}}},
               "perception": {"detector": "heuristic", "grasp_policy": "geometric"},
               "action_log": rows}
    (run / "summary.json").write_text(json.dumps(summary))
    fling_choice = {"type": "PrimitiveChoice", "primitive": "fling", "coverage": 0.2, "fling_probability": 0.99,
                    "drag_side": None, "same_side": [], "fallback_from": None, "stall_escape": False,
                    "body_in_place": False, "restore_drag": False}
    drag_choice = {**fling_choice, "primitive": "pick_drag", "coverage": 0.55, "fling_probability": 0.25,
                   "drag_side": "left", "restore_drag": True,
                   "same_side": [{"type": "SameSideMeasure", "side": "left", "distance_m": 0.123,
                                  "flat_distance_m": 0.2}]}
    nodes = {"fold_tshirt": "RUNNING", "observe": "SUCCESS", "unfold": "RUNNING"}
    recs = [_record(rows[0], 1), _record(rows[1], 2), _record(rows[2], 3)]
    lines = [
        {"tick": 1, "time_s": 0.1, "changed": nodes,
         "blackboard": {"/observation/count": 1, "/observation/keypoints": KEYPOINTS_1,
                        "/unfold/primitive": fling_choice, "/episode/action_log": []}},
        "{this line was cut off",
        {"tick": 2, "time_s": 5.0, "changed": {"unfold": "SUCCESS"},
         "blackboard": {"/episode/action_log": recs[:1], "/observation/count": 2,
                        "/observation/keypoints": KEYPOINTS_2}},
        {"tick": 3, "time_s": 5.1, "changed": {"unfold": "RUNNING"}, "blackboard": {"/unfold/primitive": drag_choice}},
        {"tick": 4, "time_s": 9.0, "changed": {}, "blackboard": {"/episode/action_log": recs[:2],
                                                                 "/observation/count": 3}},
        {"tick": 5, "time_s": 12.0, "changed": {"fold_tshirt": "FAILURE", "unfold": "SUCCESS"},
         "blackboard": {"/episode/action_log": recs}},
        {"event": "interrupted", "time_s": 12.0},
    ]
    (run / "trace.jsonl").write_text("".join((ln if isinstance(ln, str) else json.dumps(ln)) + "\n" for ln in lines))
    return run


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.srcs, self.hrefs, self.scripts = [], [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.srcs.append(a.get("src"))
        if tag in ("a", "link") and "href" in a:
            self.hrefs.append(a["href"])
        if tag == "script":
            self.scripts.append(a.get("src"))


def refs(page: Path) -> _Refs:
    r = _Refs()
    r.feed(page.read_text(encoding="utf-8"))
    return r


def assert_local_files(page: Path, links: list[str]) -> None:
    for link in links:
        assert link and "://" not in link and not link.startswith(("/", "data:", "javascript:")), link
        if link.startswith("#"):
            continue
        assert (page.parent / unquote(link)).is_file(), f"{page.name} links to {link}, which does not exist"


def test_report_shows_each_action_with_its_choice_and_coverage(tmp_path):
    run = make_run_dir(tmp_path / "run")
    page = write_report(run)
    assert page == run / "report.html"
    text = page.read_text(encoding="utf-8")
    for primitive in ("fling", "pick_drag", "fold"):
        assert f": {primitive}</h3>" in text
    for coverage in ("0.200", "0.550", "0.710", "0.420"):
        assert coverage in text
    assert "P(fling) = 0.99 at coverage 0.200" in text
    assert "d_ss = 0.123 m vs d0 = 0.200 m (ratio 0.61 &lt; 0.9: shortened)" in text
    assert "pick &amp; drag on the left side" in text and "restore: the part lies over or under" in text
    assert "restore planner" in text and "grasp policy (geometric)" in text
    assert "failed: grasp slipped" in text
    assert "image after: not recorded" in text  # the fold step's image is missing
    assert "not judged" in text  # no fold verdict
    assert "1 malformed skipped" in text
    assert "<pre>{-} fold_tshirt" in text  # the ascii tree without tree.svg
    assert 'class="statuses"' in text and 'href="#action-2"' in text


def test_report_references_only_files_that_exist_and_no_network(tmp_path):
    run = make_run_dir(tmp_path / "run")
    page = write_report(run)
    r = refs(page)
    assert len(r.srcs) == 3 + 2 + 1 + 1  # before x3 (annotated), after x2, coverage, final image
    assert_local_files(page, r.srcs + r.hrefs)
    assert r.scripts == [None]  # one inline script, nothing loaded
    assert "http" not in page.read_text(encoding="utf-8")


def test_annotated_images_differ_from_their_source(tmp_path):
    run = make_run_dir(tmp_path / "run")
    write_report(run)
    for index, source in ((1, "overhead_00_initial.png"), (2, "overhead_01_fling.png"), (3, "overhead_02_pick_drag.png")):
        drawn = cv2.imread(str(run / "report" / f"before_{index:02d}.png"))
        src = cv2.imread(str(run / source))
        assert drawn is not None and drawn.shape[1] >= src.shape[1]
        plain = cv2.resize(src, (drawn.shape[1], drawn.shape[0]), interpolation=cv2.INTER_NEAREST)
        assert (np.abs(drawn.astype(int) - plain.astype(int)).sum(axis=2) > 60).sum() > 200, index
    # the pick & drag's target (magenta) and the keypoints (yellow) are on action 2's image
    drawn = cv2.imread(str(run / "report" / "before_02.png"))
    magenta = (drawn[..., 0] > 150) & (drawn[..., 1] < 60) & (drawn[..., 2] > 150)
    yellow = (drawn[..., 0] < 60) & (drawn[..., 1] > 180) & (drawn[..., 2] > 200)
    assert magenta.sum() > 50 and yellow.sum() > 20


def test_trace_digest_skips_malformed_lines_and_pairs_choices_with_actions(tmp_path):
    run = make_run_dir(tmp_path / "run")
    d = read_trace(run / "trace.jsonl")
    assert d.found and d.skipped == 1
    assert d.choices[1]["primitive"] == "fling" and d.choices[2]["primitive"] == "pick_drag"
    assert [k["name"] for k in d.keypoints[1]] == ["left_shoulder", "left_sleeve"]
    assert d.keypoints[2][1]["uv_px"] == [14.0, 20.0]
    assert d.keypoints[3] == d.keypoints[2]  # carried over: unchanged keys are not repeated
    assert d.statuses[1]["unfold"] == "SUCCESS" and d.statuses[2]["unfold"] == "RUNNING"
    assert d.final_statuses["fold_tshirt"] == "FAILURE"
    assert not read_trace(run / "nope.jsonl").found


def test_missing_files_and_keys_are_shown_not_raised(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "not recorded" in write_report(empty).read_text(encoding="utf-8")
    run = make_run_dir(tmp_path / "run")
    for name in ("trace.jsonl", "coverage.png", "tree.txt", "overhead_00_initial.png"):
        (run / name).unlink()
    summary = json.loads((run / "summary.json").read_text())
    summary["action_log"][0] = {"index": 1}  # every other key missing
    del summary["config"], summary["coverage_final"]
    (run / "summary.json").write_text(json.dumps(summary))
    page = write_report(run)
    text = page.read_text(encoding="utf-8")
    assert "trace: not recorded" in text and "image before: not recorded" in text
    assert "Node statuses: " in text and "Tree: " in text
    assert_local_files(page, refs(page).srcs + refs(page).hrefs)
    (run / "summary.json").write_text("{ not json")
    assert write_report(run).is_file()


def _make_eval_dir(root: Path) -> Path:
    make_run_dir(root / "trials" / "multi" / "seed-7")
    make_run_dir(root / "trials" / "pp_pd" / "seed-7")
    (root / "results.md").write_text(
        "### tshirt from `mild`\n\n| Policy | Trials | Final cov. |\n|---|---|---|\n| Multi | 1 | 0.420 |\n"
        "| PP+PD | 1 | 0.420 |\n\nSome **notes** and a [link](elsewhere.md).\n\n![coverage](coverage_per_action.png)\n")
    (root / "results.json").write_text(json.dumps({
        "meta": {"fabric": "tshirt", "init": "mild", "task": "fold", "commit": "abcdef123456789",
                 "command": "python -m executive.evaluate --fabric tshirt"},
        "trials": [{"policy": "multi", "seed": 7, "coverage_final": 0.42, "folded": False},
                   {"policy": "pp+pd", "seed": 7, "coverage_final": 0.42, "folded": False},
                   {"policy": "fling", "seed": 8, "error": "RuntimeError('worker died')"}]}))
    return root


def test_table_report_links_each_trial_thumbnail_to_its_report(tmp_path):
    root = _make_eval_dir(tmp_path / "eval")
    page = write_table_report(root)
    assert page == root / "report.html"
    text = page.read_text(encoding="utf-8")
    r = refs(page)
    assert "trials/multi/seed-7/report.html" in r.hrefs and "trials/pp_pd/seed-7/report.html" in r.hrefs
    assert "trials/multi/seed-7/overhead_02_pick_drag.png" in r.srcs  # the last overhead image
    assert_local_files(page, r.srcs + r.hrefs)
    assert "<th>Final cov.</th>" in text and "<td>0.420</td>" in text  # results.md as a table
    assert "<strong>notes</strong>" in text and "coverage: " in text  # its missing plot: not recorded
    assert "trial folder: not recorded" in text and "worker died" in text  # seed 8 has no folder
    # a trial's report that was already there is left alone
    trial_page = root / "trials" / "multi" / "seed-7" / "report.html"
    trial_page.write_text("kept")
    write_table_report(root)
    assert trial_page.read_text() == "kept"
    write_table_report(root, refresh=True)
    assert trial_page.read_text() != "kept"


def test_cli_writes_the_report_the_folder_calls_for(tmp_path, capsys):
    run = make_run_dir(tmp_path / "run")
    assert main([str(run)]) == 0
    assert (run / "report.html").is_file()
    root = _make_eval_dir(tmp_path / "eval")
    assert main([str(root)]) == 0
    assert (root / "report.html").is_file()
    capsys.readouterr()
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and "neither" in err


def test_module_has_no_external_urls():
    source = Path(html_report.__file__).read_text(encoding="utf-8")
    assert "http://" not in source and "https://" not in source


def test_graphviz_svg_is_inlined_without_prolog_or_namespaces(tmp_path):
    run = make_run_dir(tmp_path / "run")
    (run / "tree.svg").write_text(
        '<?xml version="1.0" encoding="UTF-8" standalone="no"?>\n'
        '<!DOCTYPE svg PUBLIC "-//W3C//DTD SVG 1.1//EN" "http://www.w3.org/Graphics/SVG/1.1/DTD/svg11.dtd">\n'
        '<!-- Generated by graphviz -->\n<svg width="80pt" height="40pt" xmlns="http://www.w3.org/2000/svg" '
        'xmlns:xlink="http://www.w3.org/1999/xlink"><g><title>fold_tshirt</title><text>fold_tshirt</text></g></svg>\n')
    text = write_report(run).read_text(encoding="utf-8")
    assert '<svg width="80pt" height="40pt"><g><title>fold_tshirt</title>' in text
    assert "<?xml" not in text and "DOCTYPE svg" not in text and "http" not in text
    assert "<pre>{-} fold_tshirt" not in text


def test_a_withheld_centre_line_fling_is_explained_as_such():
    from executive.html_report import explain_choice

    base = {"primitive": "pick_place", "coverage": 0.7, "fling_probability": 0.99, "fallback_from": "fling"}
    row = {"primitive": "pick_place"}
    summary = {"config": {"policy": "multi"}}
    withheld = explain_choice({**base, "line_fling_withheld": True}, row, summary)
    assert any("centre-line" in line and "withheld" in line for line in withheld)
    plain = explain_choice({**base, "line_fling_withheld": False}, row, summary)
    assert any("had no valid grasp" in line for line in plain)
    assert not any("centre-line" in line for line in plain)
