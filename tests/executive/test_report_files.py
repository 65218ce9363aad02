import cv2
import numpy as np
import py_trees
import pytest

from executive import report
from executive.jsonable import to_jsonable


def _root():
    return py_trees.composites.Sequence(name="root", memory=True, children=[
        py_trees.behaviours.Success(name="a step"), py_trees.behaviours.Failure(name="another step")])


def test_without_graphviz_only_txt_and_dot(tmp_path, monkeypatch):
    monkeypatch.setattr(report.shutil, "which", lambda name: None)
    files = report.write_tree_dumps(_root(), tmp_path)
    assert set(files) == {"txt", "dot"}
    assert "a step" in (tmp_path / "tree.txt").read_text()
    assert not (tmp_path / "tree.svg").exists() and not (tmp_path / "tree.png").exists()


@pytest.mark.skipif(report.shutil.which("dot") is None, reason="graphviz's dot is not installed")
def test_with_graphviz_svg_and_png(tmp_path):
    files = report.write_tree_dumps(_root(), tmp_path)
    assert (tmp_path / "tree.svg").read_text().lstrip().startswith("<?xml")
    assert cv2.imread(str(files["png"])) is not None


def test_coverage_plot_draws_points_and_failures(tmp_path):
    path = report.plot_coverage([0.3, 0.55, 0.55, 0.85], [True, False, True], tmp_path / "c.png", 0.65, 0.8)
    img = cv2.imread(str(path))
    assert img.shape == (420, 720, 3)
    red = (img[..., 2] > 180) & (img[..., 1] < 60) & (img[..., 0] < 60)
    blue = (img[..., 0] > 150) & (img[..., 2] < 60)
    assert red.sum() > 10  # the failed action's cross
    assert blue.sum() > 100  # the coverage line


def test_jsonable_summarises_arrays_and_dataclasses():
    from skills.params import SkillResult
    mask = np.zeros((48, 64), bool)
    mask[:2] = True
    assert to_jsonable(mask) == {"type": "ndarray", "shape": [48, 64], "dtype": "bool", "true": 128}
    assert to_jsonable(SkillResult("fling", False, "x", 1.5))["reason"] == "x"
    assert to_jsonable(float("nan")) == "nan"
    assert to_jsonable(np.arange(3)) == [0, 1, 2]
