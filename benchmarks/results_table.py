"""``python -m benchmarks.results_table [--check]``: the README's results table, from the records.

Every folder ``docs/results/<name>/`` is one record. Its data is ``results.json`` (what
``executive.evaluate``, ``benchmarks.cycle_time`` and the like write), or one ``results.json`` per
arm in its sub-folders (an A/B record: ``<name>/<arm>/results.json``), and ``census.json`` where
present (``benchmarks.census``). This rewrites the block between ``<!-- results:begin -->`` and
``<!-- results:end -->`` in README.md with one row per record: what was measured (the heading of
its ``results.md`` or ``census.md``), the key figures, the seeds and their split, the commit, and a
link to the folder. Nothing in the table is typed by hand: a figure that is wrong is rerun, not
edited. ``--check`` only reports whether the block is up to date (exit 1 when it is not);
``--skip NAME`` leaves out a record folder that is still being written.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

from executive.seeds import split_of_all

REPO_ROOT = Path(__file__).resolve().parents[1]
BEGIN = "<!-- results:begin -->"
END = "<!-- results:end -->"
DATA_FILES = ("results.json", "census.json")
POLICY_SHORT = {"multi": "multi", "fling": "fling", "pp": "P&P", "pd": "P&D", "pp+pd": "P&P+P&D"}
EXIT_STALE = 1
EXIT_USAGE = 2


@dataclass
class Record:
    """One ``docs/results/<name>/`` folder: its data files by arm ("" for the folder itself)."""

    name: str
    folder: Path
    arms: list[tuple[str, str, object]] = field(default_factory=list)  # (arm, file name, parsed JSON)

    @property
    def what(self) -> str:
        for candidate in [self.folder / "results.md", self.folder / "census.md",
                          *(self.folder / arm / "results.md" for arm, _, _ in self.arms if arm)]:
            title = _heading(candidate)
            if title:
                return title
        return self.name


def _heading(md: Path) -> str | None:
    """The first Markdown heading of ``md`` without its hashes, or None."""
    if not md.is_file():
        return None
    for line in md.read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("#").strip()
    return None


def load_records(results_dir: Path, skip: tuple[str, ...] = ()) -> list[Record]:
    """Every record folder under ``results_dir``, sorted by name (hidden folders and ``skip`` left out)."""
    out = []
    for folder in sorted(p for p in Path(results_dir).iterdir()
                         if p.is_dir() and not p.name.startswith(".") and p.name not in skip):
        rec = Record(folder.name, folder)
        for fname in DATA_FILES:
            if (folder / fname).is_file():
                rec.arms.append(("", fname, json.loads((folder / fname).read_text())))
        if not rec.arms:
            for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
                for fname in DATA_FILES:
                    if (sub / fname).is_file():
                        rec.arms.append((sub.name, fname, json.loads((sub / fname).read_text())))
        out.append(rec)
    return out


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def seed_ranges(seeds) -> str:
    """``[9000, 9001, 9002, 9010]`` -> ``"9000-9002, 9010"``."""
    ordered = sorted(set(int(s) for s in seeds))
    parts, start, prev = [], None, None
    for s in ordered + [None]:
        if start is not None and s is not None and s == prev + 1:
            prev = s
            continue
        if start is not None:
            parts.append(str(start) if start == prev else f"{start}-{prev}")
        start = prev = s
    return ", ".join(parts)


def _meta(data) -> dict:
    return data.get("meta", {}) if isinstance(data, dict) else {}


def arm_seeds(data) -> list[int]:
    """The seeds of one data file: ``meta.seeds``, else its trials' or summaries' ``seed``."""
    seeds = _meta(data).get("seeds")
    if isinstance(seeds, list) and seeds:
        return [int(s) for s in seeds]
    rows = data if isinstance(data, list) else data.get("trials", []) if isinstance(data, dict) else []
    return sorted({int(r["seed"]) for r in rows if isinstance(r, dict) and r.get("seed") is not None})


def arm_commits(data) -> set[str]:
    """Commits named by one data file: ``meta.commit``, else its trials' ``commit`` fields."""
    meta = _meta(data)
    if meta.get("commit"):
        return {str(meta["commit"])}
    rows = data if isinstance(data, list) else data.get("trials", []) if isinstance(data, dict) else []
    return {str(r["commit"]) for r in rows if isinstance(r, dict) and r.get("commit")}


def _after_n(stats: dict) -> int | None:
    ns = [int(m.group(1)) for k in stats if (m := re.fullmatch(r"coverage_after_(\d+)_mean", k))]
    return min(ns) if ns else None


def evaluate_figures(data: dict) -> list[str]:
    """Per policy of an ``executive.evaluate`` record: coverage from the start to after N actions
    (only the trials that acted, when some started past the gate), the final coverage of a longer
    unfold run, and fold successes."""
    meta, out = data.get("meta", {}), []
    for policy, s in data.get("policies", {}).items():
        n, after_n = s.get("trials", 0), _after_n(s)
        label = POLICY_SHORT.get(policy, policy)
        acted = s.get("acted_trials")
        if after_n is None:
            out.append(f"{label}: {n} trials")
            continue
        if acted is not None and acted < n:
            start, after = s.get("acted_coverage_initial_mean"), s.get(f"acted_coverage_after_{after_n}_mean")
            note = f" ({acted} of {n} acted)"
        else:
            start, after, note = s.get("coverage_initial_mean"), s.get(f"coverage_after_{after_n}_mean"), ""
        text = f"{label}: coverage {start:.3f} → {after:.3f} after {after_n}" if _finite(start) and _finite(after) \
            else f"{label}: coverage n/a"
        final = s.get("coverage_final_mean")
        if meta.get("task") != "fold" and (meta.get("max_actions") or 0) > after_n and _finite(final):
            text += f", final {final:.3f}"
        rate = s.get("fold_success_rate")
        if meta.get("task") == "fold" and _finite(rate):
            text += f", folded {round(rate * n)}/{n}"
        out.append(text + note)
    return out


def summaries_figures(rows: list) -> list[str]:
    """Per tree of a list of ``executive.run`` summaries: unfolded (gate passed), folded, mean final."""
    out = []
    for tree in sorted({r.get("tree") for r in rows if isinstance(r, dict)} - {None}):
        mine = [r for r in rows if isinstance(r, dict) and r.get("tree") == tree]
        finals = [r["coverage_final"] for r in mine if _finite(r.get("coverage_final"))]
        text = (f"{tree}: unfolded {sum(r.get('coverage_after_unfold') is not None for r in mine)}/{len(mine)}, "
                f"folded {sum(bool(r.get('folded')) for r in mine)}/{len(mine)}")
        if finals:
            text += f", final coverage {sum(finals) / len(finals):.3f}"
        out.append(text)
    return out


def census_figures(data: dict) -> list[str]:
    """Folded count and the causes of the rest, most frequent first."""
    causes = {c: len(s) for c, s in data.get("causes", {}).items() if s}
    folded = len(data.get("folded", []))
    n = folded + sum(causes.values())
    text = f"folded {folded}/{n}"
    if causes:
        text += "; not folded: " + ", ".join(f"{c} {k}" for c, k in sorted(causes.items(), key=lambda kv: -kv[1]))
    return [text]


def rows_figures(data: dict) -> list[str]:
    """A ``rows`` table of ``{measure: {now, goal}}`` (``benchmarks.cycle_time``)."""
    out = []
    for name, v in data.get("rows", {}).items():
        if isinstance(v, dict) and _finite(v.get("now")):
            goal = f" (goal {v['goal']:g})" if _finite(v.get("goal")) else ""
            out.append(f"{name} {v['now']:.2f}{goal}")
    return out


def figures(data) -> list[str]:
    """The key figures of one data file, by its shape; empty for a shape this does not know."""
    if isinstance(data, list):
        return summaries_figures(data)
    if not isinstance(data, dict):
        return []
    if "policies" in data:
        return evaluate_figures(data)
    if "causes" in data:
        return census_figures(data)
    if isinstance(data.get("rows"), dict):
        return rows_figures(data)
    return []


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def row(rec: Record, link_base: Path) -> str:
    """One Markdown table row for ``rec``; links are relative to ``link_base`` (the README's folder)."""
    if rec.arms:
        parts = []
        for arm, _, data in rec.arms:
            figs = "; ".join(figures(data)) or "see the record"
            parts.append(f"{arm}: {figs}" if arm else figs)
        figs = "<br>".join(_cell(p) for p in parts)
        seeds = sorted({s for _, _, d in rec.arms for s in arm_seeds(d)})
        splits = {_meta(d).get("seed_split") or _meta(d).get("split") for _, _, d in rec.arms}
        split = splits.pop() if len(splits) == 1 and None not in splits else split_of_all(seeds)
        seed_text = f"{seed_ranges(seeds)} ({split})" if seeds else "not recorded"
        commits = sorted({c for _, _, d in rec.arms for c in arm_commits(d)})
        dirty = any(_meta(d).get("dirty") for _, _, d in rec.arms)
        commit_text = ", ".join(f"`{c[:7]}`" for c in commits) + (" (uncommitted changes)" if dirty else "") \
            if commits else "not recorded"
    else:
        figs, seed_text, commit_text = "no results.json: see results.md", "see results.md", "see results.md"
    target = rec.folder / "results.md" if (rec.folder / "results.md").is_file() else rec.folder
    link = Path(os.path.relpath(target, link_base)).as_posix()
    return f"| [{rec.name}]({link}) | {_cell(rec.what)} | {figs} | {seed_text} | {commit_text} |"


def table(records: list[Record], link_base: Path) -> str:
    lines = ["| record | what | key figures | seeds (split) | commit |", "|---|---|---|---|---|"]
    lines += [row(r, link_base) for r in records]
    return "\n".join(lines)


def render_block(results_dir: Path, readme: Path, skip: tuple[str, ...] = ()) -> str:
    """The text between the markers (markers excluded), starting and ending with a newline."""
    body = table(load_records(results_dir, skip), readme.resolve().parent)
    return ("\n<!-- Generated by `python -m benchmarks.results_table` from docs/results/*/; "
            "do not edit by hand. -->\n" + body + "\n")


def replace_block(text: str, block: str) -> str:
    """``text`` with the content between ``BEGIN`` and ``END`` replaced by ``block``."""
    i, j = text.find(BEGIN), text.find(END)
    if i < 0 or j < 0 or j < i:
        raise ValueError(f"README has no {BEGIN} ... {END} block")
    return text[:i + len(BEGIN)] + block + text[j:]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.results_table", description=__doc__.split("\n")[0])
    ap.add_argument("--results", type=Path, default=REPO_ROOT / "docs" / "results", help="the record folders")
    ap.add_argument("--readme", type=Path, default=REPO_ROOT / "README.md", help="the file whose block is rewritten")
    ap.add_argument("--check", action="store_true", help="exit 1 when the block is out of date; write nothing")
    ap.add_argument("--skip", action="append", default=[], metavar="NAME",
                    help="leave out the record folder NAME (e.g. one still being written); repeatable")
    a = ap.parse_args(argv)
    if not a.results.is_dir():
        print(f"error: no results folder {a.results}", file=sys.stderr)
        return EXIT_USAGE
    try:
        old = a.readme.read_text()
        new = replace_block(old, render_block(a.results, a.readme, tuple(a.skip)))
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    if a.check:
        if new != old:
            print(f"{a.readme}: the results table is out of date; run python -m benchmarks.results_table",
                  file=sys.stderr)
            return EXIT_STALE
        return 0
    if new != old:
        a.readme.write_text(new)
    print(f"{a.readme}: {len(load_records(a.results, tuple(a.skip)))} records")
    return 0


if __name__ == "__main__":
    sys.exit(main())
