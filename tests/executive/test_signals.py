"""SIGTERM halts like Ctrl-C (exit 143); a bad --out is one line and exit 2."""
import json
import os
import signal

import pytest

from fake_services import FakeBackend, FakeWorld, fake_services
from executive.exit_codes import EXIT_TERMINATED, EXIT_USAGE
from executive.run import main


class TerminatingBackend(FakeBackend):
    """Sends this process SIGTERM (as a supervisor would) on the ``at``-th control step."""

    def __init__(self, world, at, times=1):
        super().__init__(world)
        self.at, self.times, self.steps = at, times, 0

    def step(self):
        self.steps += 1
        if self.steps == self.at:
            for _ in range(self.times):
                os.kill(os.getpid(), signal.SIGTERM)
        return super().step()


@pytest.mark.parametrize("times", [1, 2])  # a second SIGTERM does not cut the halt or the summary short
def test_sigterm_halts_flushes_and_exits_143(tmp_path, capsys, times):
    world = FakeWorld(coverage=0.3, ticks_per_skill=20)
    backend = TerminatingBackend(world, at=5, times=times)
    out = tmp_path / "run"

    def not_handled(signum, frame):  # what runs if main installed no handler of its own
        raise RuntimeError("main did not handle SIGTERM")

    before = signal.signal(signal.SIGTERM, not_handled)
    try:
        rc = main(["--tree", "unfold", "--out", str(out)], services=fake_services(world, backend))
        assert signal.getsignal(signal.SIGTERM) is not_handled  # main put the handler back
    finally:
        signal.signal(signal.SIGTERM, before)
    assert rc == EXIT_TERMINATED == 143
    assert "Traceback" not in capsys.readouterr().err
    assert world.terminated == ["fling"]  # the running skill leaf was stopped
    assert backend.stopped >= 1 and {"left", "right"} <= set(backend.opened)
    trace = [json.loads(line) for line in (out / "trace.jsonl").read_text().splitlines()]
    assert trace[-1]["event"] == "interrupted"
    assert json.loads((out / "summary.json").read_text())["status"] == "INTERRUPTED"


def _one_line(capsys, *words):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: "), err
    for w in words:
        assert w in err, err


def test_out_naming_a_file_is_exit_2(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("x")
    assert main(["--tree", "unfold", "--out", str(f)], services=fake_services(FakeWorld())) == EXIT_USAGE
    _one_line(capsys, "--out", str(f), "is a file")
    assert f.read_text() == "x"


def test_out_that_cannot_be_created_is_exit_2(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("x")
    out = f / "run"
    world = FakeWorld()
    assert main(["--tree", "unfold", "--out", str(out)], services=fake_services(world)) == EXIT_USAGE
    _one_line(capsys, "--out", "cannot be created")
    assert world.captures == 0  # nothing ran


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_out_that_is_not_writable_is_exit_2(tmp_path, capsys):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o500)
    try:
        assert main(["--tree", "unfold", "--out", str(out)], services=fake_services(FakeWorld())) == EXIT_USAGE
    finally:
        out.chmod(0o700)
    _one_line(capsys, "--out", "not writable")


def test_dump_only_checks_out_too(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("x")
    assert main(["--tree", "unfold", "--dump-only", "--out", str(f)]) == EXIT_USAGE
    _one_line(capsys, "is a file")
