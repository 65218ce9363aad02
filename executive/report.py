"""Files an episode leaves in ``--out``: the tree as ASCII and Graphviz dot (plus SVG/PNG when
graphviz's ``dot`` binary exists), overhead images, the coverage-per-action plot, ``summary.json``.

The plot is drawn with OpenCV because matplotlib is not a dependency.
"""
from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import py_trees

from executive.jsonable import to_jsonable


def write_tree_dumps(root: py_trees.behaviour.Behaviour, out_dir: Path, stem: str = "tree") -> dict[str, Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {"txt": out_dir / f"{stem}.txt", "dot": out_dir / f"{stem}.dot"}
    files["txt"].write_text(py_trees.display.ascii_tree(root) + "\n", encoding="utf-8")
    graph = py_trees.display.dot_tree(root, visibility_level=py_trees.common.VisibilityLevel.ALL)
    files["dot"].write_text(graph.to_string(), encoding="utf-8")
    # render_dot_tree would raise FileNotFoundError without graphviz and lower-cases file names.
    if shutil.which("dot") is not None:
        for fmt in ("svg", "png"):
            path = out_dir / f"{stem}.{fmt}"
            graph.write(str(path), format=fmt)
            files[fmt] = path
    return files


def save_overhead(rgb: np.ndarray, path: Path) -> Path:
    path = Path(path)
    if not cv2.imwrite(str(path), cv2.cvtColor(np.asarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write image {path}")
    return path


@dataclass(frozen=True)
class PlotStyle:
    width_px: int = 720
    height_px: int = 420
    margin_px: int = 60
    y_max: float = 1.2


def plot_coverage(coverages: list[float], successes: list[bool], path: Path, s1: float, s2: float,
                  style: PlotStyle = PlotStyle()) -> Path:
    """Coverage after each action (index 0 = before the first action), S1/S2 as dashed lines;
    failed actions are drawn as red crosses."""
    w, h, m = style.width_px, style.height_px, style.margin_px
    img = np.full((h, w, 3), 255, np.uint8)
    n = max(1, len(coverages) - 1)
    y_max = max(style.y_max, max(coverages, default=0.0) * 1.05)

    def xy(i, c):
        return (int(m + i * (w - 2 * m) / n), int(h - m - c / y_max * (h - 2 * m)))

    black, grey = (0, 0, 0), (170, 170, 170)
    cv2.line(img, (m, h - m), (w - m, h - m), black, 1)
    cv2.line(img, (m, h - m), (m, m), black, 1)
    for c in np.arange(0.0, y_max + 1e-9, 0.2):
        x0, y0 = xy(0, c)
        cv2.line(img, (m - 4, y0), (m, y0), black, 1)
        cv2.putText(img, f"{c:.1f}", (8, y0 + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, black, 1, cv2.LINE_AA)
    for i in range(0, n + 1, max(1, n // 10)):
        x0, _ = xy(i, 0)
        cv2.line(img, (x0, h - m), (x0, h - m + 4), black, 1)
        cv2.putText(img, str(i), (x0 - 4, h - m + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.4, black, 1, cv2.LINE_AA)
    for label, s in (("S1", s1), ("S2", s2)):
        _, ys = xy(0, s)
        for x in range(m, w - m, 12):
            cv2.line(img, (x, ys), (min(x + 6, w - m), ys), grey, 1)
        cv2.putText(img, f"{label}={s}", (w - m + 4, ys + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, grey, 1, cv2.LINE_AA)
    pts = [xy(i, c) for i, c in enumerate(coverages)]
    for a, b in zip(pts, pts[1:]):
        cv2.line(img, a, b, (200, 90, 0), 2, cv2.LINE_AA)
    for i, p in enumerate(pts):
        if i > 0 and not successes[i - 1]:
            cv2.drawMarker(img, p, (0, 0, 220), cv2.MARKER_TILTED_CROSS, 10, 2)
        else:
            cv2.circle(img, p, 4, (200, 90, 0), -1, cv2.LINE_AA)
    cv2.putText(img, "coverage per action", (m, m - 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, black, 1, cv2.LINE_AA)
    cv2.putText(img, "action", (w // 2 - 20, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, black, 1, cv2.LINE_AA)
    path = Path(path)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write plot {path}")
    return path


def write_summary(summary: dict, path: Path) -> Path:
    path = Path(path)
    path.write_text(json.dumps(to_jsonable(summary), indent=2) + "\n", encoding="utf-8")
    return path
