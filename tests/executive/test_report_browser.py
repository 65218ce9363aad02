"""report.html in a real headless browser (Debian's chromium): every image loads, no console errors,
and a screenshot shows something. Skipped where no chromium is installed."""
import re
import shutil
import subprocess

import cv2
import numpy as np
import pytest

from executive.html_report import write_report, write_table_report
from test_html_report import _make_eval_dir, make_run_dir

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
# --enable-logging=stderr: the page's console messages (an uncaught error among them) go to stderr.
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--virtual-time-budget=5000",
         "--enable-logging=stderr"]


@pytest.fixture
def chromium():
    if CHROMIUM is None:
        pytest.skip("neither chromium nor chromium-browser is on PATH (apt-get install chromium): "
                    "the report's browser test is skipped")
    return CHROMIUM


def _browse(chromium, tmp_path, page, *args):
    r = subprocess.run([chromium, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}", *args, page.as_uri()],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    return r


def _check_loads(chromium, tmp_path, page):
    n_images = len(re.findall(r"<img\b", page.read_text(encoding="utf-8")))
    assert n_images > 0
    r = _browse(chromium, tmp_path, page, "--dump-dom")
    title = re.search(r"<title>([^<]*)</title>", r.stdout)
    assert title is not None, r.stdout[:500]
    assert title.group(1) == f"report ok {n_images}/{n_images}"
    assert "Uncaught" not in r.stderr, r.stderr[-2000:]


def test_episode_report_loads_every_image_and_renders(chromium, tmp_path):
    page = write_report(make_run_dir(tmp_path / "run"))
    _check_loads(chromium, tmp_path, page)
    shot = tmp_path / "report.png"
    r = _browse(chromium, tmp_path, page, f"--screenshot={shot}", "--window-size=1280,2000")
    assert "Uncaught" not in r.stderr, r.stderr[-2000:]
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[:2] == (2000, 1280)
    not_white = (img < 235).any(axis=2)
    assert not_white.mean() > 0.02 and img.std() > 10  # text, tables and images, not a blank page
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50


def test_table_report_loads_every_thumbnail(chromium, tmp_path):
    page = write_table_report(_make_eval_dir(tmp_path / "eval"))
    _check_loads(chromium, tmp_path, page)


def test_a_console_error_would_be_seen(chromium, tmp_path):
    """The check above is not vacuous: an uncaught error reaches stderr with these flags."""
    bad = tmp_path / "bad.html"
    bad.write_text("<!DOCTYPE html><html><head><title>x</title></head><body><script>no_such_name();</script>"
                   "</body></html>")
    r = _browse(chromium, tmp_path, bad, "--dump-dom")
    assert "Uncaught" in r.stderr
