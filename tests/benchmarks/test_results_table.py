"""``benchmarks.results_table``: the README block is generated from the records, one row each."""
import json

from benchmarks import results_table as rt

README = """# Project

Intro that must stay.

<!-- results:begin -->
| stale | table |
<!-- results:end -->

Text after the block.
"""


def _evaluate_record(seeds, *, task="fold", commit="abcdef1234567", split="evaluation", folded=0.4):
    n = len(seeds)
    return {"meta": {"fabric": "towel", "init": "crumpled", "task": task, "trials": n, "seeds": seeds,
                     "max_actions": 20, "seed_split": split, "commit": commit, "dirty": False},
            "policies": {"multi": {"trials": n, "coverage_initial_mean": 0.2, "coverage_after_5_mean": 0.7,
                                   "coverage_after_5_std": 0.1, "coverage_final_mean": 0.8,
                                   "fold_success_rate": folded, "acted_trials": n}},
            "trials": [{"seed": s, "policy": "multi"} for s in seeds]}


def _write(folder, name, data, md_title=None):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_text(json.dumps(data))
    if md_title:
        (folder / ("census.md" if name == "census.json" else "results.md")).write_text(f"### {md_title}\n\nbody\n")


def _tree(tmp_path):
    res = tmp_path / "docs" / "results"
    _write(res / "towel-crumpled-fold-eval", "results.json", _evaluate_record(list(range(9000, 9025))),
           "towel from crumpled, 25 evaluation seeds")
    ab = res / "tshirt-something-ab"
    ab.mkdir(parents=True)
    (ab / "results.md").write_text("# An A/B of something\n")
    _write(ab / "before", "results.json", _evaluate_record([2000, 2001], task="unfold", commit="1111111aaaa",
                                                           split="development"))
    _write(ab / "after", "results.json", _evaluate_record([2000, 2001], task="unfold", commit="2222222bbbb",
                                                          split="development"))
    _write(res / "census-tshirt", "census.json",
           {"meta": {"tree": "fold_tshirt", "seeds": [2000, 2001, 2002], "split": "development", "commit": "3333333"},
            "folded": [2001], "causes": {"sleeve under the body": [2000, 2002], "other": []}, "failed_to_run": []},
           "Failure census: fold_tshirt from crumpled, 3 development seeds")
    (res / "old-sweep").mkdir()
    (res / "old-sweep" / "results.md").write_text("# A sweep kept as text only\n")
    _write(res / "runs-list", "results.json",
           [{"tree": "fold_towel", "seed": 0, "folded": True, "coverage_after_unfold": 0.9, "coverage_final": 0.25},
            {"tree": "fold_towel", "seed": 1, "folded": False, "coverage_after_unfold": None, "coverage_final": 0.8}])
    readme = tmp_path / "README.md"
    readme.write_text(README)
    return res, readme


def _rows(text):
    block = text.split(rt.BEGIN)[1].split(rt.END)[0]
    return [line for line in block.splitlines() if line.startswith("| [")]


def test_block_is_rewritten_one_row_per_record_and_nothing_else_changes(tmp_path):
    res, readme = _tree(tmp_path)
    assert rt.main(["--results", str(res), "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert text.startswith("# Project\n\nIntro that must stay.\n\n" + rt.BEGIN)
    assert text.endswith(rt.END + "\n\nText after the block.\n")
    assert "stale" not in text
    rows = _rows(text)
    assert [r.split("]")[0][3:] for r in rows] == ["census-tshirt", "old-sweep", "runs-list", "towel-crumpled-fold-eval",
                                                    "tshirt-something-ab"]
    by_name = {r.split("]")[0][3:]: r for r in rows}
    evald = by_name["towel-crumpled-fold-eval"]
    assert "(docs/results/towel-crumpled-fold-eval/results.md)" in evald
    assert "towel from crumpled, 25 evaluation seeds" in evald
    assert "multi: coverage 0.200 → 0.700 after 5, folded 10/25" in evald
    assert "9000-9024 (evaluation)" in evald and "`abcdef1`" in evald
    ab = by_name["tshirt-something-ab"]
    assert "An A/B of something" in ab and "after: multi:" in ab and "before: multi:" in ab
    assert "after 5, final 0.800" in ab  # an unfold run longer than its after-N figure shows its final coverage
    assert "`1111111`, `2222222`" in ab and "2000-2001 (development)" in ab
    census = by_name["census-tshirt"]
    assert "folded 1/3; not folded: sleeve under the body 2" in census and "2000-2002 (development)" in census
    assert "no results.json" in by_name["old-sweep"] and "(docs/results/old-sweep/results.md)" in by_name["old-sweep"]
    runs = by_name["runs-list"]
    assert "fold_towel: unfolded 1/2, folded 1/2" in runs and "0-1 (unassigned)" in runs and "not recorded" in runs


def test_rerun_is_byte_identical_and_check_tells_stale_from_current(tmp_path):
    res, readme = _tree(tmp_path)
    assert rt.main(["--results", str(res), "--readme", str(readme), "--check"]) == rt.EXIT_STALE
    assert readme.read_text() == README  # --check writes nothing
    rt.main(["--results", str(res), "--readme", str(readme)])
    first = readme.read_bytes()
    rt.main(["--results", str(res), "--readme", str(readme)])
    assert readme.read_bytes() == first
    assert rt.main(["--results", str(res), "--readme", str(readme), "--check"]) == 0
    _write(res / "new-record", "results.json", _evaluate_record([9000]))
    assert rt.main(["--results", str(res), "--readme", str(readme), "--check"]) == rt.EXIT_STALE


def test_a_skipped_folder_has_no_row(tmp_path):
    res, readme = _tree(tmp_path)
    rt.main(["--results", str(res), "--readme", str(readme), "--skip", "old-sweep", "--skip", "runs-list"])
    names = [r.split("]")[0][3:] for r in _rows(readme.read_text())]
    assert names == ["census-tshirt", "towel-crumpled-fold-eval", "tshirt-something-ab"]


def test_missing_markers_or_folder_is_a_usage_error(tmp_path):
    res, readme = _tree(tmp_path)
    readme.write_text("# no block here\n")
    assert rt.main(["--results", str(res), "--readme", str(readme)]) == rt.EXIT_USAGE
    assert readme.read_text() == "# no block here\n"
    assert rt.main(["--results", str(tmp_path / "nope"), "--readme", str(readme)]) == rt.EXIT_USAGE


def test_seed_ranges_and_a_record_without_seeds():
    assert rt.seed_ranges([9002, 9000, 9001, 9010, 9012, 9011]) == "9000-9002, 9010-9012"
    assert rt.seed_ranges([5]) == "5"
    assert rt.figures({"meta": {}}) == []
