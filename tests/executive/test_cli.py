import subprocess
import sys

import pytest

from executive.run import main


def test_help_answers():
    r = subprocess.run([sys.executable, "-m", "executive.run", "--help"], capture_output=True, text=True)
    assert r.returncode == 0
    assert "--tree" in r.stdout


def test_unknown_tree_lists_known(capsys):
    assert main(["--tree", "fold_sock"]) == 2
    err = capsys.readouterr().err
    assert "fold_sock" in err and "fold_tshirt" in err and "fold_towel" in err


@pytest.mark.parametrize("argv,words", [
    (["--init", "bunched"], ["--init", "bunched"]),
    (["--seed", "-1"], ["--seed"]),
    (["--seed", "abc"], ["--seed", "abc"]),
    (["--max-actions", "0"], ["--max-actions"]),
    (["--s1", "0.9", "--s2", "0.8"], ["S1", "S2"]),
    (["--s2", "1.5"], ["S2"]),
    (["--fabric", "sock"], ["--fabric", "sock"]),
    (["--tree", "fold_tshirt", "--fabric", "towel"], ["fold_tshirt", "towel"]),
    (["--tree", "fold_towel", "--init", "tucked_sleeve"], ["tucked_sleeve", "towel"]),
    (["--bogus"], ["--bogus"]),
    (["--policy", "sock"], ["unknown policy", "sock"]),
    (["--fold-carry", "each"], ["--fold-carry", "each"]),
    (["--line-fling-below", "-0.1"], ["--line-fling-below"]),
    (["--line-fling-below", "nan"], ["--line-fling-below"]),
])
def test_bad_options_give_one_line_and_exit_2(argv, words, capsys, tmp_path):
    assert main(argv + ["--out", str(tmp_path / "o"), "--dump-only"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ")
    for w in words:
        assert w in err


def test_missing_weights_file_exit_2(capsys, tmp_path):
    missing = tmp_path / "keypoints.pt"
    assert main(["--keypoint-weights", str(missing), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(missing) in err and "does not exist" in err
    # The way out it names must be one: leaving the option out now gives the shipped UNet.
    assert "--heuristic-keypoints" in err


@pytest.mark.parametrize("tree", ["fold_tshirt", "fold_towel", "unfold"])
def test_dump_only_writes_the_tree_files(tree, tmp_path, capsys):
    out = tmp_path / tree
    assert main(["--tree", tree, "--dump-only", "--out", str(out)]) == 0
    txt = (out / "tree.txt").read_text()
    dot = (out / "tree.dot").read_text()
    assert "unfolded? (coverage > 0.8, keypoints)" in txt and "observe (initial)" in txt
    assert dot.startswith("digraph") and "choose primitive (Eq. 3/Eq. 4)" in dot
    assert not (out / "trace.jsonl").exists() and not (out / "summary.json").exists()
    import shutil
    if shutil.which("dot"):
        assert (out / "tree.svg").stat().st_size > 0 and (out / "tree.png").stat().st_size > 0


def test_s2_override_reaches_the_tree(tmp_path):
    out = tmp_path / "o"
    assert main(["--tree", "unfold", "--dump-only", "--s2", "0.9", "--s1", "0.5", "--out", str(out)]) == 0
    assert "unfolded? (coverage > 0.9, keypoints)" in (out / "tree.txt").read_text()


def test_missing_grasp_weights_file_exit_2(capsys, tmp_path):
    missing = tmp_path / "grasp.pt"
    assert main(["--grasp-weights", str(missing), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(missing) in err


def test_corrupt_weights_file_is_one_line_exit_2(capsys, tmp_path):
    bad = tmp_path / "keypoints.pt"
    bad.write_bytes(b"not a checkpoint")
    rc = main(["--keypoint-weights", str(bad), "--dump-only", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith("error: ")


def test_paper_gate_turns_our_unfold_additions_off():
    from executive.run import parse_options
    from trees.gate import PAPER_GATE

    ours = parse_options(["--tree", "fold_towel"]).config.unfold
    assert ours.flat_gate.bar_for("towel") == 0.9 and ours.stall_escape.enabled and ours.folded_edge.enabled
    assert ours.policy.drag_below_ratio == 0.9
    paper = parse_options(["--tree", "fold_towel", "--paper-gate"]).config.unfold
    assert paper.flat_gate == PAPER_GATE and paper.flat_gate.bar_for("towel") is None
    assert not paper.stall_escape.enabled and not paper.folded_edge.enabled
    assert paper.policy.drag_below_ratio == 1.0
    assert paper.line_fling.max_coverage is None


def test_fold_carry_reaches_the_towel_fold_config():
    from executive.run import parse_options

    assert parse_options(["--tree", "fold_towel"]).config.towel_fold.carry == "longer"
    assert parse_options(["--tree", "fold_towel", "--fold-carry", "corners"]).config.towel_fold.carry == "corners"


def test_line_fling_below_reaches_the_unfold_config():
    from executive.run import parse_options

    assert parse_options([]).config.unfold.line_fling.max_coverage == 0.6
    assert parse_options(["--line-fling-below", "0.7"]).config.unfold.line_fling.max_coverage == 0.7
    assert parse_options(["--line-fling-below", "inf"]).config.unfold.line_fling.max_coverage is None


def test_the_shipped_unet_is_the_default_keypoint_detector(capsys, tmp_path):
    from executive.run import parse_options
    from perception.keypoints.unet import DEFAULT_WEIGHTS

    assert parse_options(["--tree", "fold_tshirt"]).keypoint_weights == DEFAULT_WEIGHTS
    assert parse_options(["--tree", "fold_tshirt", "--heuristic-keypoints"]).keypoint_weights is None
    other = tmp_path / "w.pt"
    assert parse_options(["--tree", "fold_tshirt", "--keypoint-weights", str(other)]).keypoint_weights == other
    rc = main(["--heuristic-keypoints", "--keypoint-weights", str(other), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "exclude each other" in err
