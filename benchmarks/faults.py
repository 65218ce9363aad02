"""Fault campaign: ``python -m benchmarks.faults [--episodes 200] [--backend fake|pybullet] [--tree unfold]
[--types slip,stop_short,...] [--out docs/results/faults]``; ``--render DIR/results.json`` writes
``DIR/results.md`` again from the record alone.

Runs ``--episodes`` episodes of ``executive.run``, one injected fault each (``executive.faults``),
the fault types in turn, on the development seeds (``executive.seeds``): the seed picks the
episode's ``--seed`` and draws the fault's moment (a motion step in 1-300, or an overhead capture
in 2-8; a slip's grippers; a bad frame's kind; how far an off-view fault slides the cloth). Prints
per fault type:

- ``injected``: the fault fired (its moment came before the episode ended);
- ``recovered``: the episode went on after it (another skill started, or the tree succeeded);
- ``clean_end``: exit code 0 or 1 and matching the status (0 only for SUCCESS), ``summary.json``
  written, a failure reason when it failed, both grippers open, the arms still, no traceback;
- ``crashed``: an exception escaped ``executive.run.main``, another exit code, or no summary;
- ``hung``: the episode did not end within ``--episode-timeout`` wall seconds;
- ``detected``: the episode's record names the fault: a failed action's or the episode's reason,
  or, in its trace, an action's failure category (a skill that stopped short), a frame fault an
  observation met (``trees.observe``'s ``/observation/frame_faults``, recovered ones included) or
  an observation whose mask the image border cut (``/observation/view_cut``).

A scheduled fault the backend cannot produce (an off-view fault on a backend that cannot move its
cloth) is not injected; its run records why (``not_injectable``).

Writes ``results.json`` (``rows``: fault type -> those counts, ``runs``: one record per episode,
``meta``) and ``results.md`` into ``--out``.

``--backend fake`` (the default) is the executive tests' fake cell (``tests/executive/
fake_services.py``): the production tree and ``SkillLeaf`` machinery with a fixed joint-space plan
per skill on a kinematic robot, the production masker, scripted coverage and keypoints; an
episode takes well under a second. Its watchdog wall bound is shortened to 0.2 s, since its ticks
take microseconds. ``--backend pybullet`` wraps the dry-run cell's backend instead (minutes per
episode, the default watchdog).
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import signal
import sys
import tempfile
import time
import traceback
from dataclasses import replace
from pathlib import Path

from executive.faults import FaultSchedule, FaultType, FaultyBackend
from executive.loop import watchdog_defaults
from executive.seeds import development_seeds, split_of_all
from skills.errors import FailureCategory
from trees.keys import ACTION_LOG_KEY, OBS_VIEW_CUT_KEY
from trees.observe import OBS_FRAME_FAULTS_KEY

DEFAULT_OUT = Path("docs") / "results" / "faults"
COLUMNS = ("injected", "recovered", "clean_end", "crashed", "hung", "detected")
# What in an episode's reasons names each fault (the words the responses give).
SIGNATURES = {
    FaultType.SLIP: ("lost the cloth", "no cloth grasped"),
    FaultType.STOP_SHORT: ("away from the current joints",),
    FaultType.BAD_FRAME: ("stale frame", "bad frame"),
    FaultType.BACKEND_EXCEPTION: ("InjectedBackendError",),
    FaultType.OFF_VIEW: ("cloth out of view",),
    FaultType.HUNG: ("hung: no progress",),
}
RESPONSES = (
    "- slip: the skills' grasp checks (`CheckHolding` after a lift or drag) fail the skill, the leaf "
    "opens the grippers and goes back to where it began, and the tree observes again and goes on. A slip "
    "after a skill's last check would go unnoticed.",
    "- stop_short: a motion cut short in the middle of a skill is met by the next one, whose trajectory "
    "no longer starts where the arm stopped: the backend refuses it (the simulator does the same) and the "
    "skill fails. A cut last motion is met where every skill ends its motions (`skills.base.SkillLeaf`): "
    "the arms are compared with where that trajectory ends, and past `ArrivalConfig.tolerance_rad` "
    "(0.02 rad) the skill fails as STOPPED_SHORT with the numbers. Either way the leaf takes the arms back "
    "to where the skill began and the tree observes again and goes on. A cut that leaves the arms within "
    "the tolerance is not reported, since the next motion can start from there: on the fake, whose joints "
    "move at 1 rad/s, a cut in a motion's last 0.02 s (the gap between `injected` and `detected`).",
    "- bad_frame: the Observe leaf (`trees.observe`) rejects a stale frame (timestamp not newer than the "
    "previous capture's while the backend clock moved on), most of the depth NaN or zero, the masker's "
    "refusal and an empty mask, waits 0.1 s of backend time and captures again, up to 3 captures "
    "(`ObserveConfig`); only then does the observation fail, with a reason naming the fault. The "
    "injected fault spoils one capture, so the next one is good.",
    "- backend_exception: the skill leaf's guard turns it into a backend failure and the episode stops "
    "at once (a broken robot is not retried); outside a leaf's guard the tick loop ends the episode as "
    "ERROR.",
    "- off_view: the cloth slides 0.3-0.5 m across the table (along y, where the table reaches past the "
    "view) just before an overhead capture. The Observe leaf finds its mask cut by the image border "
    "(`ObserveConfig.view_cut_min_px`, 8 mask pixels or more on a border row or column) and records it "
    "(`/observation/view_cut`); the unfold gate stays shut while it is cut, and the tree "
    "(`trees.recentre`) carries the visible cloth toward the view centre with a low pick & place "
    "(`perception.grasping.recentre`: picks on the cloth's leading side, two arms first, the carry "
    "centring the visible part; only candidates the arms can execute), observes again and carries again "
    "while it is still cut, up to 3 times (`RecentreConfig.max_recentres`), then goes on. With nothing "
    "graspable or within reach, or still cut after those, the episode fails with a reason that starts "
    "\"cloth out of view\". The fake backend's box moves only by the recentre's place minus its pick, so "
    "`recovered` here says the tree brought it back, not how well a real cloth follows a carry.",
    "- hung: the tick loop's watchdog ends the episode as HUNG (backend clock still for 200 ticks and, "
    "on the fake backend, 0.2 s of wall time).",
)
_FAKE_DIR = Path(__file__).resolve().parents[1] / "tests" / "executive"


class _EpisodeTimeout(BaseException):
    """The campaign's own limit on one episode's wall time (not an Exception: nothing may catch it)."""


class _CountingBackend(FaultyBackend):
    """Notes how many skills had started when the fault fired."""

    def __init__(self, inner, schedule, started):
        super().__init__(inner, schedule)
        self._started = started
        self.started_at_fault: int | None = None

    def _fired(self, fault, detail):
        super()._fired(fault, detail)
        if self.started_at_fault is None:
            self.started_at_fault = self._started()


def _fake_services(schedule):
    if str(_FAKE_DIR) not in sys.path:
        sys.path.insert(0, str(_FAKE_DIR))
    from fake_services import FakeWorld, MovingBackend, frame_checking_masker, moving_services

    world = FakeWorld(coverage=0.3)
    inner = MovingBackend(world)
    backend = _CountingBackend(inner, schedule, lambda: len(world.calls))
    services = moving_services(world, backend, masker=frame_checking_masker())
    return services, backend, inner, lambda: len(world.calls)


def _pybullet_services(schedule):
    from executive.run import default_services

    base = default_services()
    box = {}

    def started():
        return box["calls"][0]

    def cell(options, perception):
        c = base.cell(options, perception)
        inner = c.backend
        backend = _CountingBackend(inner, schedule, started)
        box.update(inner=inner, backend=backend, calls=[0])
        kwargs = dict(c.setup_kwargs, backend=backend)
        return replace(c, backend=backend, setup_kwargs=kwargs)

    def emit(line):  # an executed or refused attempt is one line: count skills started by them
        if line.startswith(("action ", "refused ")):
            box["calls"][0] += 1

    services = replace(base, cell=cell, emit=emit)
    return services, box, None, started


def _traced(trace_path: Path) -> dict:
    """From an episode's trace.jsonl: the frame fault kinds its observations met, how many times an
    observation's mask was cut by the view, and the failure categories of its actions (the last
    action log)."""
    found = {"frame_faults": set(), "categories": set(), "view_cuts": 0}
    if not trace_path.exists():
        return found
    log = []
    for line in trace_path.read_text().splitlines():
        board = json.loads(line).get("blackboard", {})
        for fault in board.get(OBS_FRAME_FAULTS_KEY) or ():
            found["frame_faults"].add(fault.get("kind"))
        if board.get(OBS_VIEW_CUT_KEY):
            found["view_cuts"] += 1
        log = board.get(ACTION_LOG_KEY, log) or log
    found["categories"] = {r.get("category") for r in log if isinstance(r, dict)} - {"", None}
    return found


def _named(kind: FaultType, summary: dict, traced: dict) -> bool:
    if kind is FaultType.BAD_FRAME and traced["frame_faults"]:
        return True
    if kind is FaultType.STOP_SHORT and FailureCategory.STOPPED_SHORT.value in traced["categories"]:
        return True
    if kind is FaultType.OFF_VIEW and traced["view_cuts"]:
        return True
    texts = [summary.get("failure_reason") or ""] + [r.get("reason") or "" for r in summary.get("action_log", [])]
    return any(sig in t for t in texts for sig in SIGNATURES[kind])


def run_one(index: int, seed: int, kind: FaultType, tree: str, backend_kind: str, timeout_s: float) -> dict:
    schedule = FaultSchedule.draw(seed, kinds=[kind], motion_steps=(1, 300), captures=(2, 8))
    fault = schedule.faults[0]
    if backend_kind == "fake":
        services, backend, inner, started = _fake_services(schedule)
    else:
        services, box, inner, started = _pybullet_services(schedule)
    record = {"episode": index, "seed": seed, "fault": kind.value, "scheduled": fault.describe()}
    err = io.StringIO()

    def expire(signum, frame):
        raise _EpisodeTimeout()

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, timeout_s)
    rc, crash, hung = None, "", False
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        try:
            from executive.run import main

            watchdog = watchdog_defaults(stall_wall_s=0.2) if backend_kind == "fake" else contextlib.nullcontext()
            with watchdog, contextlib.redirect_stderr(err):
                rc = main(["--tree", tree, "--seed", str(seed), "--out", str(out)], services)
        except _EpisodeTimeout:
            hung = True
        except Exception:  # noqa: BLE001 - a crash is what the campaign counts
            crash = traceback.format_exc(limit=3)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, previous)
        summary_path = out / "summary.json"
        summary = json.loads(summary_path.read_text()) if summary_path.exists() else None
        traced = _traced(out / "trace.jsonl")
    if backend_kind != "fake":
        backend, inner = box.get("backend"), box.get("inner")
    record["wall_s"] = time.perf_counter() - t0
    log = backend.log if backend is not None else []
    record["injected"] = bool(log)
    record["detail"] = log[0].detail if log else ""
    record["not_injectable"] = "; ".join(why for _, why in getattr(backend, "not_injectable", ()))
    record.update(exit_code=rc, hung=hung, crash=crash, stderr=err.getvalue()[-500:])
    record["status"] = summary.get("status") if summary else None
    record["failure_reason"] = summary.get("failure_reason") if summary else None
    record["crashed"] = bool(crash) or (not hung and (rc not in (0, 1) or summary is None))
    try:  # grippers open and arms still at the end
        still = inner is not None and not inner.busy and not any(inner.is_holding(a) for a in ("left", "right"))
    except Exception:  # noqa: BLE001 - a closed simulator cannot say
        still = False
    record["clean_end"] = bool(
        not hung and not record["crashed"] and summary is not None and "Traceback" not in err.getvalue()
        and rc == (0 if summary["status"] == "SUCCESS" else 1)
        and (summary["status"] == "SUCCESS" or bool(summary["failure_reason"])) and still)
    after = getattr(backend, "started_at_fault", None)
    record["recovered"] = bool(log) and summary is not None and (
        summary["status"] == "SUCCESS" or (after is not None and started() > after))
    record["detected"] = bool(log) and summary is not None and _named(kind, summary, traced)
    record["frame_faults"] = sorted(traced["frame_faults"])
    record["view_cuts"] = traced["view_cuts"]
    return record


def tally(runs: list[dict], kinds) -> dict:
    rows = {}
    for kind in kinds:
        mine = [r for r in runs if r["fault"] == kind.value]
        rows[kind.value] = {c: sum(bool(r[c]) for r in mine) for c in COLUMNS}
        rows[kind.value]["episodes"] = len(mine)
    return rows


def render_md(result: dict) -> str:
    m, rows = result["meta"], result["rows"]
    head = ["fault type", "episodes", *COLUMNS, "recovery rate"]
    lines = ["# Fault campaign", "", f"`{m['command']}` at commit `{m['commit'][:7]}`"
             f"{' (uncommitted changes)' if m['dirty'] else ''}: {m['episodes']} episodes of `{m['tree']}` "
             f"on the {m['backend']} backend, one injected fault each, {m['seed_split']} seeds "
             f"{m['seeds'][0]}-{m['seeds'][-1]}; {m['wall_s']:.0f} s wall.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    total = {c: 0 for c in ("episodes", *COLUMNS)}
    for name, row in rows.items():
        rate = f"{row['recovered'] / row['injected']:.0%}" if row["injected"] else "n/a"
        lines.append("| " + " | ".join([name, str(row["episodes"]), *(str(row[c]) for c in COLUMNS), rate]) + " |")
        for c in total:
            total[c] += row[c]
    rate = f"{total['recovered'] / total['injected']:.0%}" if total["injected"] else "n/a"
    lines.append("| **all** | " + " | ".join([str(total["episodes"]), *(str(total[c]) for c in COLUMNS), rate]) + " |")
    skipped = [r for r in result["runs"] if r.get("not_injectable")]
    lines += ["", "Columns: see the docstring of `benchmarks/faults.py`. The off-view fault (issue 23's (e), the "
                  "cloth partly out of the camera's view) slides the cloth through the backend's optional "
                  "`displace_cloth`, which the fake cell and the dry-run world have."]
    if skipped:
        lines += ["", f"{len(skipped)} scheduled fault{'s' if len(skipped) > 1 else ''} could not be injected "
                      f"(not counted as injected): {skipped[0]['not_injectable']}."]
    lines += ["", "## The responses", "", *RESPONSES]
    return "\n".join(lines) + "\n"


def render(path: Path) -> str:
    """``results.md`` from a ``results.json`` of this campaign alone."""
    return render_md(json.loads(path.read_text()))


def main(argv: list[str] | None = None) -> int:
    from executive.evaluate import render_command

    rc = render_command(sys.argv[1:] if argv is None else list(argv), render)
    if rc is not None:
        return rc
    p = argparse.ArgumentParser(prog="python -m benchmarks.faults", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--backend", choices=("fake", "pybullet"), default="fake")
    p.add_argument("--tree", default="unfold")
    p.add_argument("--types", default=",".join(k.value for k in FaultType),
                   help="comma-separated fault types, taken in turn")
    p.add_argument("--episode-timeout", type=float, default=None,
                   help="wall seconds after which an episode counts as hung (default: 20 fake, 900 pybullet)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    a = p.parse_args(argv)
    try:
        kinds = [FaultType(k.strip()) for k in a.types.split(",") if k.strip()]
    except ValueError as e:
        print(f"error: {e}; known: {', '.join(k.value for k in FaultType)}", file=sys.stderr)
        return 2
    if a.episodes < 1 or not kinds:
        print("error: need --episodes >= 1 and at least one fault type", file=sys.stderr)
        return 2
    timeout = a.episode_timeout or (20.0 if a.backend == "fake" else 900.0)
    seeds = development_seeds(a.episodes)
    t0 = time.perf_counter()
    runs = []
    for i, seed in enumerate(seeds):
        kind = kinds[i % len(kinds)]
        r = run_one(i, seed, kind, a.tree, a.backend, timeout)
        runs.append(r)
        flags = " ".join(c for c in COLUMNS if r[c])
        print(f"[{i + 1}/{len(seeds)}] seed {seed} {r['scheduled']}: {r['status']} rc {r['exit_code']} ({flags})",
              file=sys.stderr, flush=True)
    rows = tally(runs, kinds)
    from executive.provenance import git_state

    argv_ = sys.argv[1:] if argv is None else list(argv)
    meta = {"command": " ".join(["python", "-m", "benchmarks.faults", *argv_]), **git_state(),
            "episodes": a.episodes, "backend": a.backend, "tree": a.tree, "seeds": seeds,
            "seed_split": split_of_all(seeds), "episode_timeout_s": timeout, "wall_s": time.perf_counter() - t0}
    result = json.loads(json.dumps({"meta": meta, "rows": rows, "runs": runs}))  # as --render reads it back
    header = ["fault type", "episodes", *COLUMNS]
    print("  ".join(f"{h:>17}" for h in header))
    for name, row in rows.items():
        print("  ".join(f"{v:>17}" for v in [name, row["episodes"], *(row[c] for c in COLUMNS)]))
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "results.json").write_text(json.dumps(result, indent=2) + "\n")
    (a.out / "results.md").write_text(render_md(result))
    print(f"-> {a.out / 'results.json'}, {a.out / 'results.md'}", file=sys.stderr)
    bad = sum(r["crashed"] or r["hung"] for r in runs)
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
