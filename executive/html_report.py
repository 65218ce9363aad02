"""``report.html``: an episode folder, or an ``executive.evaluate`` folder, as one page to look at.

``write_report(run_dir)`` reads only what ``executive.run`` already left in the folder
(``summary.json``, ``overhead_NN_*.png``, ``coverage.png``, ``tree.svg`` or ``tree.txt``,
``trace.jsonl``) and writes ``report.html`` beside them, with the annotated overhead images in
``report/``: per action, the overhead image before it with the grasp and place points, the fling
line, the drag target and that observation's detected keypoints drawn on it; the primitive and
why it was chosen (Eq. 3's fling probability, Eq. 4's distances against d0, the restore, stall and
fallback flags); who proposed the grasp; coverage before and after; the outcome. Then the coverage
curve, the tree with each node's status at the end of each action, and the fold verdict.

``write_table_report(eval_dir)`` writes ``report.html`` for an evaluation: its results table and a
thumbnail per trial (the trial's last overhead image) linking to that trial's ``report.html``
(written first where it is missing).

The pages are self-contained: relative links to files in the folder, no script but one that sets
``document.title`` to ``report ok <loaded>/<total>`` once the page's images have loaded (for a
headless-browser check), no network. Whatever is missing (an image, the trace, a summary key) is
shown as "not recorded"; malformed trace lines are skipped.

``python -m executive.html_report RUN_OR_EVAL_DIR`` writes the one that fits the folder.
"""
from __future__ import annotations

import argparse
import html
import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

import cv2
import numpy as np

from executive.exit_codes import EXIT_OK, EXIT_USAGE

NOT_RECORDED = "not recorded"
REPORT_NAME = "report.html"
IMAGE_DIR = "report"
STATUSES = ("SUCCESS", "FAILURE", "RUNNING", "INVALID")
_STATUS_LETTER = {"SUCCESS": "S", "FAILURE": "F", "RUNNING": "R", "INVALID": "\u00b7"}
_MIN_WIDTH_PX = 480  # smaller overhead images are scaled up (nearest) before drawing
_OVERHEAD = re.compile(r"^overhead_(\d+)_.*\.png$")

# BGR
_PICK = (60, 170, 0)
_PLACE = (220, 90, 0)
_LINE = (0, 140, 255)
_DRAG = (200, 0, 200)
_KEYPOINT = (0, 220, 255)
_HIDDEN = (160, 160, 160)

_CSS = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 1400px; }
h1 { font-size: 1.5em; } h2 { margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0; }
td, th { border: 1px solid #ccc; padding: 2px 6px; text-align: left; vertical-align: top; }
.kv th { background: #f4f4f4; font-weight: normal; }
.action { border: 1px solid #ddd; padding: 0.6em 1em; margin: 1em 0; }
.action.failed { border-color: #d66; } .action.refused { border-color: #bbb; background: #fafafa; }
.images { display: flex; flex-wrap: wrap; gap: 1em; }
figure { margin: 0; } figcaption { font-size: 0.85em; color: #555; }
img.main { max-width: 640px; width: 100%; } img.after { max-width: 320px; width: 100%; }
img.thumb { width: 160px; }
.missing { color: #a00; font-style: italic; }
pre { background: #f8f8f8; padding: 0.5em; overflow-x: auto; }
.statuses { font-family: monospace; font-size: 0.8em; }
.statuses td { padding: 0 3px; text-align: center; }
.statuses td.node { text-align: left; white-space: pre; }
.S { background: #c8eec8; } .F { background: #f4c0c0; } .R { background: #fff0a0; }
.legend span { display: inline-block; margin-right: 1em; }
.swatch { display: inline-block; width: 0.9em; height: 0.9em; vertical-align: middle; margin-right: 0.3em; }
.scroll { overflow-x: auto; }
.tree svg { max-width: 100%; height: auto; }
"""

# Counts the images that loaded; the browser test reads the title.
_SCRIPT = """<script>
window.addEventListener("load", function () {
  var imgs = document.images, ok = 0;
  for (var i = 0; i < imgs.length; i++) {
    if (imgs[i].complete && imgs[i].naturalWidth > 0) { ok++; }
  }
  document.title = "report ok " + ok + "/" + imgs.length;
});
</script>"""


# ---------------------------------------------------------------------------------------------------
# reading


def _read_json(path: Path):
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None


def _dict(value) -> dict:
    return value if isinstance(value, dict) else {}


def _list(value) -> list:
    return value if isinstance(value, list) else []


def _int(value) -> int | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return None


def _number(value) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def _point(value) -> tuple[float, float] | None:
    if isinstance(value, (list, tuple)) and len(value) == 2:
        u, v = _number(value[0]), _number(value[1])
        if u is not None and v is not None:
            return u, v
    return None


def _find_key(tree, key: str, depth: int = 0):
    """The first value of ``key`` anywhere in nested dicts (a configuration's field)."""
    if depth > 8 or not isinstance(tree, dict):
        return None
    if key in tree:
        return tree[key]
    for v in tree.values():
        found = _find_key(v, key, depth + 1)
        if found is not None:
            return found
    return None


@dataclass
class TraceDigest:
    """What the report takes from ``trace.jsonl``, keyed by action index or observation count."""

    found: bool = False
    lines: int = 0
    skipped: int = 0
    records: dict = field(default_factory=dict)  # action index -> the trace's ActionRecord
    choices: dict = field(default_factory=dict)  # action index -> PrimitiveChoice when it was logged
    statuses: dict = field(default_factory=dict)  # action index -> {node: status} at its last tick
    keypoints: dict = field(default_factory=dict)  # observation count -> [keypoint dicts]
    final_statuses: dict = field(default_factory=dict)
    node_order: list = field(default_factory=list)  # in order of first appearance


def read_trace(path: Path) -> TraceDigest:
    digest = TraceDigest()
    try:
        f = Path(path).open(encoding="utf-8", errors="replace")
    except OSError:
        return digest
    digest.found = True
    state: dict = {}
    nodes: dict = {}
    seen_log = 0
    with f:
        for raw in f:
            if not raw.strip():
                continue
            digest.lines += 1
            try:
                line = json.loads(raw)
            except ValueError:
                digest.skipped += 1
                continue
            if not isinstance(line, dict) or "event" in line:
                continue
            changes = {}
            for name, value in _dict(line.get("changed")).items():
                if str(name).startswith("/"):
                    changes[name] = value  # a blackboard key recorded among the node changes
                elif value in STATUSES:
                    if name not in nodes:
                        digest.node_order.append(name)
                    nodes[name] = value
            changes.update(_dict(line.get("blackboard")))
            state.update(changes)
            if "/observation/count" in changes or "/observation/keypoints" in changes:
                count = _int(state.get("/observation/count"))
                kps = _dict(state.get("/observation/keypoints")).get("keypoints")
                if count is not None and isinstance(kps, list):
                    digest.keypoints[count] = kps
            log = changes.get("/episode/action_log")
            if isinstance(log, list):
                if len(log) < seen_log:
                    seen_log = 0
                for rec in log[seen_log:]:
                    index = _int(_dict(rec).get("index"))
                    if index is None:
                        continue
                    digest.records[index] = rec
                    choice = state.get("/unfold/primitive")
                    digest.choices[index] = choice if isinstance(choice, dict) else None
                    digest.statuses[index] = dict(nodes)
                seen_log = len(log)
    digest.final_statuses = dict(nodes)
    return digest


def _tree_lines(run_dir: Path) -> list[tuple[int, str]]:
    """(depth, node name) from ``tree.txt`` (py_trees' ascii tree: four spaces a level, a symbol,
    the name)."""
    try:
        text = (run_dir / "tree.txt").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return []
    out = []
    for line in text.splitlines():
        m = re.match(r"^( *)(\S+) (.+)$", line)
        if m:
            out.append((len(m.group(1)) // 4, m.group(3).strip()))
    return out


def _overheads(run_dir: Path) -> dict[int, Path]:
    out: dict[int, Path] = {}
    try:
        paths = sorted(run_dir.iterdir())
    except OSError:
        return out
    for p in paths:
        m = _OVERHEAD.match(p.name)
        if m and p.is_file():
            out.setdefault(int(m.group(1)), p)
    return out


# ---------------------------------------------------------------------------------------------------
# drawing


def _to_px(uv, scale: int) -> tuple[int, int]:
    return int(round((uv[0] + 0.5) * scale - 0.5)), int(round((uv[1] + 0.5) * scale - 0.5))


def _label(img, text: str, at: tuple[int, int], color, size: float) -> None:
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, size, 1)
    x, y = at
    cv2.rectangle(img, (x - 1, y - th - 2), (x + tw + 1, y + base), (0, 0, 0), -1)
    cv2.putText(img, text, at, cv2.FONT_HERSHEY_SIMPLEX, size, color, 1, cv2.LINE_AA)


def draw_action(image_bgr: np.ndarray, params: dict, keypoints: list | None) -> np.ndarray:
    """The overhead image (scaled up when small) with the action's points and the keypoints."""
    h, w = image_bgr.shape[:2]
    s = max(1, int(math.ceil(_MIN_WIDTH_PX / max(w, 1))))
    img = cv2.resize(image_bgr, (w * s, h * s), interpolation=cv2.INTER_NEAREST) if s > 1 else image_bgr.copy()
    H, W = img.shape[:2]
    t = max(2, int(round(W / 320)))
    r = 3 * t
    font = 0.5 * max(1.0, W / 640)

    for kp in keypoints or []:
        kp = _dict(kp)
        uv = _point(kp.get("uv_px"))
        if uv is None:
            continue
        p = _to_px(uv, s)
        visible = kp.get("visible", True) is not False
        color = _KEYPOINT if visible else _HIDDEN
        cv2.circle(img, p, r, (0, 0, 0), -1 if visible else t + 2, cv2.LINE_AA)
        cv2.circle(img, p, r - 1, color, -1 if visible else t, cv2.LINE_AA)
        _label(img, str(kp.get("name", "")), (p[0] + r + 2, p[1] - r), color, font)

    def pick_place(a, b):
        pa, pb = _to_px(a, s), _to_px(b, s)
        cv2.arrowedLine(img, pa, pb, (255, 255, 255), t + 2, cv2.LINE_AA, tipLength=0.15)
        cv2.arrowedLine(img, pa, pb, _PLACE, t, cv2.LINE_AA, tipLength=0.15)
        cv2.circle(img, pa, r + t, _PICK, -1, cv2.LINE_AA)
        cv2.circle(img, pb, r + t, _PLACE, t, cv2.LINE_AA)

    pick, place = _point(params.get("pick_px")), _point(params.get("place_px"))
    if pick is not None and place is not None:
        pick_place(pick, place)
    for a, b in zip(_list(params.get("picks_px")), _list(params.get("places_px"))):
        a, b = _point(a), _point(b)
        if a is not None and b is not None:
            pick_place(a, b)

    center, angle = _point(params.get("center_px")), _number(params.get("angle_rad"))
    if center is not None and angle is not None:
        d = np.array([math.cos(angle), math.sin(angle)])
        c = np.array(center)
        width = _number(params.get("width_px"))
        drag = _point(params.get("drag_to_px"))
        if width is not None and width > 0:
            g1, g2 = tuple(c - 0.5 * width * d), tuple(c + 0.5 * width * d)
            cv2.line(img, _to_px(g1, s), _to_px(g2, s), _LINE, t, cv2.LINE_AA)
            for g in (g1, g2):
                cv2.circle(img, _to_px(g, s), r + t, _PICK, -1, cv2.LINE_AA)
            drag_from = g2
            if drag is not None:  # the first grasp pins, the second is dragged
                p1 = _to_px(g1, s)
                cv2.rectangle(img, (p1[0] - r - t, p1[1] - r - t), (p1[0] + r + t, p1[1] + r + t), _DRAG, t)
        else:  # the grasps are the cloth mask's extremes on this line: the whole line is drawn
            reach = 2.0 * (w + h)
            a, b = _to_px(tuple(c - reach * d), s), _to_px(tuple(c + reach * d), s)
            ok, a, b = cv2.clipLine((0, 0, W, H), a, b)
            if ok:
                cv2.line(img, a, b, _LINE, t, cv2.LINE_AA)
            drag_from = center
        cv2.drawMarker(img, _to_px(center, s), _LINE, cv2.MARKER_CROSS, 4 * r, t)
        if drag is not None:
            cv2.arrowedLine(img, _to_px(drag_from, s), _to_px(drag, s), _DRAG, t, cv2.LINE_AA, tipLength=0.15)
            cv2.drawMarker(img, _to_px(drag, s), _DRAG, cv2.MARKER_TILTED_CROSS, 4 * r, t)
    return img


# ---------------------------------------------------------------------------------------------------
# html pieces


def _e(value) -> str:
    return html.escape(str(value), quote=True)


def _href(rel: str) -> str:
    return _e(quote(rel.replace("\\", "/")))


def _missing(what: str = NOT_RECORDED) -> str:
    return f'<span class="missing">{_e(what)}</span>'


def _fmt(value, spec: str = ".3f") -> str:
    v = _number(value)
    return NOT_RECORDED if v is None else format(v, spec)


def _fmt_html(value, spec: str = ".3f") -> str:
    v = _number(value)
    return _missing() if v is None else _e(format(v, spec))


def _kv_table(rows: list[tuple[str, str]]) -> str:
    body = "".join(f"<tr><th>{_e(k)}</th><td>{v}</td></tr>" for k, v in rows)
    return f'<table class="kv">{body}</table>'


def _img(rel: str, alt: str, cls: str) -> str:
    return f'<img class="{cls}" src="{_href(rel)}" alt="{_e(alt)}">'


def describe_params(params: dict) -> str:
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        if isinstance(v, (list, tuple)):
            return "(" + ", ".join(fmt(x) for x in v) + ")"
        return str(v)

    return " ".join(f"{k}={fmt(v)}" for k, v in params.items() if k != "type" and v is not None)


def explain_choice(choice: dict | None, row: dict, summary: dict) -> list[str]:
    """Why this primitive: one plain-text line per reason."""
    phase = row.get("phase")
    if phase == "fold":
        return ["a step of the fold sequence (planned from the keypoints; no Eq. 3/Eq. 4 choice)"]
    if phase == "recentre":
        return ["the image border cut the cloth's mask: a carry back toward the view centre (trees.recentre; "
                "no Eq. 3/Eq. 4 choice)"]
    if not isinstance(choice, dict):
        return ["primitive choice not recorded (no /unfold/primitive in the trace)"]
    config = _dict(summary.get("config"))
    mode = config.get("policy")
    s1, s2 = _number(config.get("s1")), _number(config.get("s2"))
    primitive = choice.get("primitive", NOT_RECORDED)
    p, c = _number(choice.get("fling_probability")), _number(choice.get("coverage"))
    lines = []
    bars = f" (S1 = {s1:g}, S2 = {s2:g})" if s1 is not None and s2 is not None else ""
    if mode in ("fling", "pp", "pd"):
        lines.append(f"fixed by --policy {mode}: no Eq. 3 draw, no Eq. 4 test (coverage {_fmt(c)})")
    elif mode == "pp+pd":
        lines.append(f"--policy pp+pd: no Eq. 3 draw, Eq. 4 alone (coverage {_fmt(c)})")
    else:
        lines.append(f"Eq. 3: P(fling) = {_fmt(p, '.2f')} at coverage {_fmt(c)}{bars}")
        if choice.get("stall_escape"):
            lines.append("stall escape: the quasi-static actions stalled, so a fling (not drawn)")
        elif choice.get("folded_edge"):
            lines.append("the towel lies open but for a strip folded back along an edge: a fling by that edge or "
                         "the one opposite (not drawn)")
        elif choice.get("body_in_place"):
            lines.append("Eq. 3 drew a fling, but the body lies on its registered place and a part does not: "
                         "quasi-static instead")
        elif primitive == "fling" and not choice.get("fallback_from"):
            lines.append("the draw gave a fling (dynamic)")
        else:
            lines.append("the draw gave a quasi-static action")
    if primitive != "fling" or choice.get("fallback_from"):
        ratio_bar = _number(_find_key(_dict(summary.get("provenance")).get("config"), "drag_below_ratio"))
        measures = [m for m in _list(choice.get("same_side")) if isinstance(m, dict)]
        if mode not in ("fling", "pp", "pd"):
            if not measures:
                lines.append("Eq. 4: no same-side keypoint pair detected (K_ss false): pick & place")
            for m in measures:
                d, d0 = _number(m.get("distance_m")), _number(m.get("flat_distance_m"))
                text = f"Eq. 4, {m.get('side', '?')} side: d_ss = {_fmt(d)} m vs d0 = {_fmt(d0)} m"
                if d is not None and d0:
                    ratio = d / d0
                    text += f" (ratio {ratio:.2f}"
                    if ratio_bar is not None:
                        text += f" {'<' if ratio < ratio_bar else '>='} {ratio_bar:g}: "
                        text += "shortened" if ratio < ratio_bar else "not shortened"
                    text += ")"
                lines.append(text)
        if choice.get("drag_side"):
            lines.append(f"pick & drag on the {choice['drag_side']} side")
    if choice.get("restore_drag"):
        lines.append("restore: the part lies over or under the body, so a pick & drag with the other arm "
                     "pinning the body")
    if choice.get("line_fling_withheld"):
        lines.append(f"fallback: the chosen {choice['fallback_from']} had only centre-line grasps (no edge known), "
                     f"withheld at this coverage: {primitive} instead")
    elif choice.get("fallback_from"):
        lines.append(f"fallback: the chosen {choice['fallback_from']} had no valid grasp, {primitive} used instead")
    if choice.get("primitive") not in (None, row.get("primitive")):
        lines.append(f"(the policy chose {choice.get('primitive')}; the attempt ran {row.get('primitive')})")
    return lines


def _source_text(row: dict, record: dict, summary: dict) -> str:
    source = row.get("source", record.get("source"))
    if source is None:
        return _missing()
    if source == "restore":
        return "restore planner (a part placed back onto its registered place)"
    if source:
        return _e(source)
    policy = _dict(summary.get("perception")).get("grasp_policy")
    return "grasp policy" + (f" ({_e(policy)})" if policy else "")


@dataclass
class _Context:
    run_dir: Path
    summary: dict
    trace: TraceDigest
    overheads: dict
    images: dict  # observation count -> image file name (the observation before an action)


def _before_images(rows: list[dict], trace: TraceDigest, overheads: dict, run_dir: Path) -> dict:
    """Observation count -> its overhead image: the first observation is ``overhead_00_*``; every
    attempt's image is the observation after it (the trace's ``observation_index`` + 1)."""
    images = {}
    if 0 in overheads:
        images[1] = overheads[0].name
    for row in rows:
        index, image = _int(row.get("index")), row.get("image")
        rec = _dict(trace.records.get(index))
        obs = _int(rec.get("observation_index"))
        if obs is not None and isinstance(image, str) and (run_dir / image).is_file():
            images.setdefault(obs + 1, image)
    return images


def _observation_of(position: int, rows: list[dict], ctx: _Context) -> tuple[int | None, str | None]:
    """The observation an attempt was planned on, and its image. Without the trace: the image after
    the last executed attempt before it (a refused plan leaves the cloth where it was)."""
    row = rows[position]
    obs = _int(_dict(ctx.trace.records.get(_int(row.get("index")))).get("observation_index"))
    if obs is not None:
        # An observation with no image of its own (the fold's first, right after the unfold's last)
        # saw the cloth as the one before it did: no action came between them.
        earlier = [k for k in ctx.images if k <= obs]
        return obs, ctx.images[max(earlier)] if earlier else None
    for prev in reversed(rows[:position]):
        image = prev.get("image")
        if prev.get("executed", True) and isinstance(image, str) and (ctx.run_dir / image).is_file():
            return None, image
    return None, ctx.images.get(1)


def _action_section(position: int, rows: list[dict], ctx: _Context) -> str:
    row = rows[position]
    index = _int(row.get("index"))
    label = index if index is not None else position + 1
    executed = row.get("executed", True) is not False
    success = row.get("success")
    primitive = row.get("primitive", NOT_RECORDED)
    params = _dict(row.get("params")) or _dict(_dict(ctx.trace.records.get(index)).get("params"))
    obs, before = _observation_of(position, rows, ctx)
    keypoints = ctx.trace.keypoints.get(obs) if obs is not None else None

    figures = []
    if before is not None:
        src = cv2.imread(str(ctx.run_dir / before), cv2.IMREAD_COLOR)
        if src is not None:
            out_name = f"{IMAGE_DIR}/before_{label:02d}.png" if isinstance(label, int) else f"{IMAGE_DIR}/before.png"
            out = ctx.run_dir / out_name
            out.parent.mkdir(parents=True, exist_ok=True)
            if cv2.imwrite(str(out), draw_action(src, params, keypoints)):
                kp_note = "" if keypoints is not None else "; keypoints not recorded"
                figures.append(f"<figure>{_img(out_name, f'before action {label}', 'main')}<figcaption>before "
                               f"({_e(before)}){_e(kp_note)}</figcaption></figure>")
    if not figures:
        figures.append(f"<figure>{_missing('image before: ' + NOT_RECORDED)}</figure>")
    after = row.get("image")
    if isinstance(after, str) and (ctx.run_dir / after).is_file():
        figures.append(f"<figure>{_img(after, f'after action {label}', 'after')}<figcaption>after "
                       f"({_e(after)})</figcaption></figure>")
    else:
        figures.append(f"<figure>{_missing('image after: ' + NOT_RECORDED)}</figure>")

    choice = ctx.trace.choices.get(index)
    why = "<br>".join(_e(line) for line in explain_choice(choice, row, ctx.summary))
    before_c, after_c = _number(row.get("coverage_before")), _number(row.get("coverage_after"))
    delta = f" ({after_c - before_c:+.3f})" if before_c is not None and after_c is not None else ""
    if success is True:
        outcome = "ok"
    elif success is False:
        outcome = "failed: " + _e(row.get("reason") or "no reason recorded")
    else:
        outcome = _missing()
    heading = "Action" if executed else "Refused attempt"
    info = _kv_table([
        ("primitive", _e(primitive)),
        ("why", why),
        ("source", _source_text(row, _dict(ctx.trace.records.get(index)), ctx.summary)),
        ("phase", _e(row.get("phase", NOT_RECORDED))),
        ("label", _e(row.get("label", NOT_RECORDED))),
        ("parameters", _e(describe_params(params)) if params else _missing()),
        ("coverage", f"{_fmt_html(before_c)} &rarr; {_fmt_html(after_c)}{_e(delta)}"),
        ("outcome", outcome),
        ("duration", f"{_fmt_html(row.get('duration_s'), '.1f')} s"),
    ])
    cls = "action" + ("" if executed else " refused") + (" failed" if executed and success is False else "")
    note = "" if executed else ("<p>The skill refused this plan before moving (not an action); the loop "
                                "falls back to the choice's next-best candidate.</p>")
    return (f'<section class="{cls}" id="action-{_e(label)}"><h3>{heading} {_e(label)}: {_e(primitive)}</h3>'
            f'{note}<div class="images">{"".join(figures)}</div>{info}</section>')


_LEGEND = ('<p class="legend">'
           + "".join(f'<span><span class="swatch" style="background: rgb({c[2]},{c[1]},{c[0]})"></span>{_e(t)}</span>'
                     for c, t in ((_PICK, "grasp / pick"), (_PLACE, "place (arrow: pick to place)"),
                                  (_LINE, "fling / drag line, its centre crossed"),
                                  (_DRAG, "drag target, pinned grasp"),
                                  (_KEYPOINT, "keypoint (visible)"), (_HIDDEN, "keypoint (not visible)")))
           + "</p>")


def _status_table(ctx: _Context, rows: list[dict]) -> str:
    tree = _tree_lines(ctx.run_dir)
    order = [(depth, name) for depth, name in tree]
    known = {name for _, name in order}
    order += [(0, name) for name in ctx.trace.node_order if name not in known]
    if not order or not ctx.trace.found:
        return f"<p>Node statuses: {_missing()}</p>"
    columns = []
    for row in rows:
        index = _int(row.get("index"))
        if index in ctx.trace.statuses:
            columns.append((str(index), f"#action-{index}", ctx.trace.statuses[index]))
    columns.append(("end", None, ctx.trace.final_statuses))
    head = "".join(f'<th><a href="{_e(link)}">{_e(t)}</a></th>' if link else f"<th>{_e(t)}</th>"
                   for t, link, _ in columns)
    body = []
    for depth, name in order:
        cells = []
        for _, _, statuses in columns:
            status = statuses.get(name)
            letter = _STATUS_LETTER.get(status, "")
            css = f' class="{letter}"' if letter in ("S", "F", "R") else ""
            cells.append(f'<td{css} title="{_e(status or "")}">{_e(letter)}</td>')
        body.append(f'<tr><td class="node">{_e("  " * depth + name)}</td>{"".join(cells)}</tr>')
    note = ""
    if not ctx.trace.statuses:
        note = "<p>Per-action columns: " + _missing() + " (no action log in the trace).</p>"
    return ("<p>Each node's status at the last tick of each action (S success, F failure, R running, "
            "\u00b7 not ticked / invalid, blank: not ticked yet); the last column is the episode's end.</p>"
            + note + f'<div class="scroll"><table class="statuses"><tr><th>node</th>{head}</tr>'
            + "".join(body) + "</table></div>")


def _tree_picture(run_dir: Path) -> str:
    try:
        svg = (run_dir / "tree.svg").read_text(encoding="utf-8", errors="replace")
    except OSError:
        svg = None
    if svg and "<svg" in svg:
        svg = svg[svg.index("<svg"):]
        svg = re.sub(r"<!--.*?-->", "", svg, flags=re.S)
        svg = re.sub(r'\s+xmlns(:\w+)?="[^"]*"', "", svg)  # inline SVG needs no namespace declarations
        return f'<div class="tree scroll">{svg}</div>'
    try:
        return f"<pre>{_e((run_dir / 'tree.txt').read_text(encoding='utf-8', errors='replace'))}</pre>"
    except OSError:
        return f"<p>Tree: {_missing()}</p>"


def _verdict(summary: dict) -> str:
    folded = summary.get("folded")
    verdict = summary.get("fold_verdict")
    rows = [("folded", _e("yes" if folded else "no") if isinstance(folded, bool) else _missing()),
            ("fold sequence completed", _e(summary["fold_sequence_completed"])
             if isinstance(summary.get("fold_sequence_completed"), bool) else _missing())]
    if isinstance(verdict, dict):
        rows += [("judge", _e("accepted" if verdict.get("success") else "rejected")),
                 ("mean node distance", f"{_fmt_html(_number(verdict.get('mean_distance_m')), '.4f')} m"),
                 ("area ratio to the ideal fold", _fmt_html(verdict.get("area_ratio"), ".3f")),
                 ("judge's reason", _e(verdict.get("reason") or "-"))]
    else:
        rows.append(("judge", _missing("not judged (the fold sequence did not complete, or no judge)")))
    return _kv_table(rows)


def _overview(summary: dict) -> str:
    def text(key):
        v = summary.get(key)
        if v is None:
            return _missing()
        return _e(v) if v != "" else "-"

    config = _dict(summary.get("config"))
    perception = _dict(summary.get("perception"))
    prov = _dict(summary.get("provenance"))
    commit = prov.get("commit")
    return _kv_table([
        ("tree", text("tree")), ("fabric", text("fabric")), ("start state", text("init")), ("seed", text("seed")),
        ("status", text("status")), ("failure reason", text("failure_reason")),
        ("coverage", f"{_fmt_html(summary.get('coverage_initial'))} initial, "
                     f"{_fmt_html(summary.get('coverage_after_unfold'))} when the fold began, "
                     f"{_fmt_html(summary.get('coverage_final'))} final"),
        ("actions", f"{text('actions')} ({text('actions_succeeded')} succeeded), "
                    f"{text('refused_attempts')} refused plans"),
        ("time", f"{_fmt_html(summary.get('backend_time_s'), '.1f')} s simulated, "
                 f"{_fmt_html(summary.get('wall_time_s'), '.1f')} s wall"),
        ("policy", f"{_e(config.get('policy', NOT_RECORDED))}, S1 = {_fmt_html(config.get('s1'), 'g')}, "
                   f"S2 = {_fmt_html(config.get('s2'), 'g')}, at most {_e(config.get('max_actions', '?'))} actions"),
        ("perception", f"keypoints: {_e(perception.get('detector', NOT_RECORDED))}; "
                       f"grasps: {_e(perception.get('grasp_policy', NOT_RECORDED))}"),
        ("commit", _e(str(commit)[:12]) if commit else _missing()),
    ])


def _page(title: str, body: str) -> str:
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{_e(title)}</title><style>{_CSS}</style></head>\n<body>\n{body}\n{_SCRIPT}\n</body></html>\n")


def _write(path: Path, text: str) -> Path:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
    return path


# ---------------------------------------------------------------------------------------------------
# the two pages


def write_report(run_dir: Path) -> Path:
    """``report.html`` for one ``executive.run`` episode folder; returns its path."""
    run_dir = Path(run_dir)
    summary = _dict(_read_json(run_dir / "summary.json"))
    rows = [r for r in _list(summary.get("action_log")) if isinstance(r, dict)]
    trace = read_trace(run_dir / "trace.jsonl")
    overheads = _overheads(run_dir)
    ctx = _Context(run_dir, summary, trace, overheads, _before_images(rows, trace, overheads, run_dir))

    title = "FabricFold episode"
    if summary:
        title += f": {summary.get('tree', '?')}, {summary.get('fabric', '?')} from {summary.get('init', '?')}, " \
                 f"seed {summary.get('seed', '?')}"
    parts = [f"<h1>{_e(title)}</h1>"]
    parts.append(_overview(summary) if summary else f"<p>summary.json: {_missing()}</p>")
    parts.append("<h2>Fold verdict</h2>" + _verdict(summary))
    parts.append("<h2>Coverage per action</h2>")
    parts.append(_img("coverage.png", "coverage per action", "main") if (run_dir / "coverage.png").is_file()
                 else f"<p>{_missing()}</p>")
    parts.append(f"<h2>Actions ({len(rows)} attempts)</h2>")
    if not trace.found:
        trace_note = "trace: " + NOT_RECORDED
    else:
        trace_note = f"trace: {trace.lines} lines" + (f", {trace.skipped} malformed skipped" if trace.skipped else "")
    parts.append(f"<p>{_e(trace_note)}</p>{_LEGEND}")
    if not rows:
        parts.append(f"<p>Action log: {_missing()}</p>")
    for position in range(len(rows)):
        try:
            parts.append(_action_section(position, rows, ctx))
        except Exception as e:  # one odd row must not cost the whole page
            parts.append(f'<section class="action">{_missing(f"attempt {position + 1} could not be shown: {e!r}")}'
                         "</section>")
    final = max(overheads) if overheads else None
    if final is not None:
        parts.append("<h2>Final overhead image</h2>"
                     + f"<figure>{_img(overheads[final].name, 'final overhead image', 'main')}"
                     f"<figcaption>{_e(overheads[final].name)}</figcaption></figure>")
    parts.append("<h2>Tree</h2>" + _tree_picture(run_dir) + _status_table(ctx, rows))
    return _write(run_dir / REPORT_NAME, _page(title, "\n".join(parts)))


def _inline_md(text: str) -> str:
    out = _e(text)
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", out)
    out = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", out)
    return re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", out)  # links: their text only


def markdown_to_html(text: str, base_dir: Path) -> str:
    """The subset of Markdown that ``results.md`` uses: headings, tables, lists, paragraphs and
    images (kept only where the file exists beside it)."""
    out, para, items = [], [], []
    lines = text.splitlines()

    def flush():
        if para:
            out.append(f"<p>{_inline_md(' '.join(para))}</p>")
            para.clear()
        if items:
            out.append("<ul>" + "".join(f"<li>{_inline_md(i)}</li>" for i in items) + "</ul>")
            items.clear()

    i = 0
    while i < len(lines):
        line = lines[i].strip()
        if line.startswith("|"):
            flush()
            table = []
            while i < len(lines) and lines[i].strip().startswith("|"):
                table.append(lines[i].strip())
                i += 1
            html_rows = []
            for k, t in enumerate(table):
                if re.fullmatch(r"\|[\s:|-]+\|?", t):
                    continue
                cells = [c.strip() for c in t.strip("|").split("|")]
                tag = "th" if k == 0 else "td"
                html_rows.append("<tr>" + "".join(f"<{tag}>{_inline_md(c)}</{tag}>" for c in cells) + "</tr>")
            out.append("<table>" + "".join(html_rows) + "</table>")
            continue
        m_head = re.match(r"^(#{1,6})\s+(.*)$", line)
        m_img = re.fullmatch(r"!\[([^\]]*)\]\(([^)\s]+)\)", line)
        if not line:
            flush()
        elif m_head:
            flush()
            level = min(6, len(m_head.group(1)) + 1)
            out.append(f"<h{level}>{_inline_md(m_head.group(2))}</h{level}>")
        elif m_img:
            flush()
            alt, src = m_img.groups()
            if "://" not in src and not src.startswith("/") and (base_dir / src).is_file():
                out.append(f"<p>{_img(src, alt, 'main')}</p>")
            else:
                out.append(f"<p>{_e(alt)}: {_missing()}</p>")
        elif line.startswith("- "):
            if para:
                out.append(f"<p>{_inline_md(' '.join(para))}</p>")
                para.clear()
            items.append(line[2:])
        elif items and lines[i].startswith("  "):
            items[-1] += " " + line
        else:
            para.append(line)
        i += 1
    flush()
    return "\n".join(out)


def _trial_dirs(eval_dir: Path) -> list[Path]:
    def key(p: Path):
        m = re.match(r"^seed-(\d+)$", p.name)
        return (p.parent.name, int(m.group(1)) if m else -1, p.name)

    trials = eval_dir / "trials"
    if not trials.is_dir():
        return []
    return sorted((p for p in trials.glob("*/seed-*") if p.is_dir()), key=key)


def write_table_report(eval_dir: Path, refresh: bool = False) -> Path:
    """``report.html`` for an ``executive.evaluate`` folder; a trial's own report is written first
    where it is missing (or always, with ``refresh``). Returns the page's path."""
    eval_dir = Path(eval_dir)
    results = _dict(_read_json(eval_dir / "results.json"))
    meta = _dict(results.get("meta"))
    entries = {}
    for t in _list(results.get("trials")):
        t = _dict(t)
        if "policy" in t and "seed" in t:
            entries[(str(t["policy"]).replace("+", "_"), str(t["seed"]))] = t

    title = "FabricFold evaluation"
    if meta:
        title += f": {meta.get('fabric', '?')} from {meta.get('init', '?')}, task {meta.get('task', '?')}"
    parts = [f"<h1>{_e(title)}</h1>"]
    if meta:
        commit = meta.get("commit")
        parts.append(_kv_table([("command", f"<code>{_e(meta.get('command', NOT_RECORDED))}</code>"),
                                ("commit", _e(str(commit)[:12]) if commit else _missing()),
                                ("seeds", _e(meta["seed_split"]) if meta.get("seed_split") else _missing())]))
    parts.append("<h2>Results</h2>")
    try:
        md = (eval_dir / "results.md").read_text(encoding="utf-8", errors="replace")
        parts.append(markdown_to_html(md, eval_dir))
    except OSError:
        parts.append(f"<p>results.md: {_missing()}</p>")
    if (eval_dir / "coverage_per_action.png").is_file() and "coverage_per_action.png" not in parts[-1]:
        parts.append(_img("coverage_per_action.png", "coverage per action", "main"))

    rows = []
    seen = set()
    for trial in _trial_dirs(eval_dir):
        policy, seed = trial.parent.name, trial.name.removeprefix("seed-")
        seen.add((policy, seed))
        summary = _dict(_read_json(trial / "summary.json"))
        entry = {**entries.get((policy, seed), {}), **summary}
        rel = trial.relative_to(eval_dir).as_posix()
        report = trial / REPORT_NAME
        note = ""
        if summary and (refresh or not report.is_file()):
            try:
                write_report(trial)
            except Exception as e:  # a trial whose report fails keeps its row, without the link
                note = f"report failed: {e!r}"
        overheads = _overheads(trial)
        thumb = (_img(f"{rel}/{overheads[max(overheads)].name}", f"{policy} seed {seed}, final overhead image",
                      "thumb") if overheads else _missing("no image"))
        if report.is_file():
            cell = f'<a href="{_href(rel + "/" + REPORT_NAME)}">{thumb}<br>report</a>'
        else:
            cell = thumb + "<br>" + _missing(note or "report: " + NOT_RECORDED)
        rows.append((policy, seed, entry, cell))
    for (policy, seed), entry in entries.items():
        if (policy, seed) not in seen:
            rows.append((policy, seed, entry, _missing("trial folder: " + NOT_RECORDED)))

    parts.append(f"<h2>Trials ({len(rows)})</h2>")
    if not rows:
        parts.append(f"<p>{_missing()}</p>")
    else:
        head = ("<tr><th>policy</th><th>seed</th><th>final image / report</th><th>coverage initial &rarr; final</th>"
                "<th>folded</th><th>actions</th><th>status</th><th>failure reason</th></tr>")
        body = []
        for policy, seed, entry, cell in rows:
            folded = entry.get("folded")
            body.append(
                f"<tr><td>{_e(policy)}</td><td>{_e(seed)}</td><td>{cell}</td>"
                f"<td>{_fmt_html(entry.get('coverage_initial'))} &rarr; {_fmt_html(entry.get('coverage_final'))}</td>"
                f"<td>{_e('yes' if folded else 'no') if isinstance(folded, bool) else _missing()}</td>"
                f"<td>{_e(entry.get('actions', NOT_RECORDED))}</td><td>{_e(entry.get('status', NOT_RECORDED))}</td>"
                f"<td>{_e(entry.get('failure_reason') or entry.get('error') or '')}</td></tr>")
        parts.append(f'<div class="scroll"><table>{head}{"".join(body)}</table></div>')
    return _write(eval_dir / REPORT_NAME, _page(title, "\n".join(parts)))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m executive.html_report",
                                description="Write report.html for an executive.run episode folder "
                                            "or an executive.evaluate folder.")
    p.add_argument("folder", type=Path, help="an episode folder (summary.json) or an evaluation folder "
                                             "(results.json, trials/)")
    p.add_argument("--refresh", action="store_true", help="evaluation folder: rewrite every trial's report too")
    a = p.parse_args(argv)
    folder = a.folder
    if (folder / "summary.json").is_file():
        path = write_report(folder)
    elif (folder / "results.json").is_file() or (folder / "trials").is_dir():
        path = write_table_report(folder, refresh=a.refresh)
    else:
        print(f"error: {folder} is neither an episode folder (summary.json) nor an evaluation folder "
              f"(results.json, trials/)", file=sys.stderr)
        return EXIT_USAGE
    print(path)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
