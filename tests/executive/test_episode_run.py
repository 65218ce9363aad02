import json

import pytest

from fake_services import FakeBackend, FakeWorld, fake_services
from executive.run import main


def _read_trace(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_towel_episode_on_fakes_writes_every_file(tmp_path):
    world = FakeWorld(fabric="towel", coverage=0.3, uv={"corner1": (12.0, 14.0), "corner2": (52.0, 14.0),
                                                          "corner3": (52.0, 34.0), "corner4": (12.0, 34.0)})
    lines = []
    out = tmp_path / "run"
    rc = main(["--tree", "fold_towel", "--init", "mild", "--out", str(out)], services=fake_services(world, lines=lines))
    assert rc == 0
    for name in ("tree.txt", "tree.dot", "trace.jsonl", "coverage.png", "summary.json", "overhead_00_initial.png"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "SUCCESS" and summary["folded"] is True
    # The summary's coverage is what the (fake) coverage estimator measured at the end.
    assert summary["coverage_final"] == pytest.approx(world.coverage)
    assert summary["coverage_initial"] == pytest.approx(0.3)
    n = summary["actions"]
    assert n == summary["attempts"] == len(summary["action_log"]) == len([ln for ln in lines
                                                                         if ln.startswith("action ")])
    assert summary["fold_actions"] == 2 and summary["unfold_actions"] == n - 2
    for row in summary["action_log"]:
        assert (out / row["image"]).exists()
    first_action = next(ln for ln in lines if ln.startswith("action  1"))
    assert "fling" in first_action and "coverage 0.300 -> 0.550" in first_action
    assert lines[-1].startswith("summary: SUCCESS")
    trace = _read_trace(out / "trace.jsonl")
    assert trace[0]["tick"] == 1 and trace[0]["changed"]["fold_towel"] == "RUNNING"
    assert "/observation/coverage" in trace[0]["blackboard"]
    assert trace[-1]["changed"]["fold_towel"] == "SUCCESS"
    assert [t["tick"] for t in trace] == list(range(1, len(trace) + 1))


def test_failed_episode_exits_1_with_reason(tmp_path):
    world = FakeWorld(coverage=0.3, gain={})
    out = tmp_path / "run"
    assert main(["--tree", "unfold", "--max-actions", "3", "--out", str(out)], services=fake_services(world)) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "FAILURE" and summary["actions"] == 3
    assert "action budget spent: 3 of 3" in summary["failure_reason"]


class InterruptingBackend(FakeBackend):
    """Raises KeyboardInterrupt (as Ctrl-C would) on the ``at``-th control step."""

    def __init__(self, world, at):
        super().__init__(world)
        self.at, self.steps = at, 0

    def step(self):
        self.steps += 1
        if self.steps == self.at:
            raise KeyboardInterrupt
        return super().step()


def test_ctrl_c_terminates_skills_flushes_trace_exit_130(tmp_path):
    world = FakeWorld(coverage=0.3, ticks_per_skill=20)
    backend = InterruptingBackend(world, at=5)
    out = tmp_path / "run"
    rc = main(["--tree", "unfold", "--out", str(out)], services=fake_services(world, backend))
    assert rc == 130
    assert world.terminated == ["fling"]  # the running skill leaf was stopped (INVALID)
    assert backend.stopped >= 1 and {"left", "right"} <= set(backend.opened)
    trace = _read_trace(out / "trace.jsonl")
    assert trace[-1]["event"] == "interrupted"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "INTERRUPTED"


def test_refused_first_attempt_keeps_initial_coverage_and_pairs_observations(tmp_path):
    # The initial observation, a refused plan and the next observation all happen in one tick.
    world = FakeWorld(coverage=0.3)
    world.script("fling", "refused: clearance")
    lines = []
    out = tmp_path / "run"
    assert main(["--tree", "unfold", "--out", str(out)], services=fake_services(world, lines=lines)) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["coverage_initial"] == pytest.approx(0.3)
    assert summary["refused_attempts"] == 1 and summary["attempts"] == summary["actions"] + 1
    assert lines[1].startswith("refused  1") and "coverage 0.300 -> 0.300" in lines[1]
    assert lines[2].startswith("action  2") and "coverage 0.300 -> 0.550" in lines[2]


def test_two_episodes_in_one_process_do_not_share_blackboard_state(tmp_path):
    for i in range(2):
        world = FakeWorld(coverage=0.3)
        out = tmp_path / f"run{i}"
        assert main(["--tree", "unfold", "--out", str(out)], services=fake_services(world)) == 0
        summary = json.loads((out / "summary.json").read_text())
        assert summary["coverage_initial"] == pytest.approx(0.3)
        assert summary["action_log"][0]["index"] == 1


def test_unmeasurable_final_state_is_reported_not_invented(tmp_path):
    class LosesCloth(FakeBackend):
        """After the first action the cloth is out of view: the masker finds nothing."""

    world = FakeWorld(coverage=0.85)
    world.uv = {}  # no keypoints: the gate stays closed, so the loop acts
    backend = LosesCloth(world)
    services = fake_services(world, backend)

    from kinematics.errors import PerceptionError

    class EmptyMasker:
        calls = 0

        def mask(self, frame):
            EmptyMasker.calls += 1
            if EmptyMasker.calls > 2:
                raise PerceptionError("no cloth in view")
            return frame.rgb[..., 0] > 0

    from dataclasses import replace
    kit = services.perception(None)
    services = replace(services, perception=lambda options: replace(kit, masker=EmptyMasker()))
    out = tmp_path / "run"
    assert main(["--tree", "unfold", "--out", str(out)], services=services) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["coverage_final"] is None
    assert "final measurement failed: no cloth in view" == summary["coverage_final_note"]
    assert "no cloth in view" in summary["failure_reason"]


def test_policy_option_reaches_the_tree(tmp_path):
    world = FakeWorld(coverage=0.9, uv={})  # gate closed (no keypoints): the loop acts until the budget
    out = tmp_path / "run"
    rc = main(["--tree", "unfold", "--policy", "fling", "--max-actions", "3", "--out", str(out)],
              services=fake_services(world))
    assert rc == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["policy"] == "fling"
    assert [r["primitive"] for r in summary["action_log"]] == ["fling"] * 3  # Eq. 3 would say 1 % fling
