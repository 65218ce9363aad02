import py_trees
from py_trees.common import Status

from fake_services import FakeBackend, FakeWorld
from executive.loop import LoopConfig, run_loop


class _Forever(py_trees.behaviour.Behaviour):
    """RUNNING forever, advancing the backend one control period per tick."""

    def __init__(self, backend):
        super().__init__(name="forever")
        self.backend = backend

    def update(self):
        self.backend.step()
        return Status.RUNNING


def test_backend_time_limit_is_on_the_backend_clock():
    backend = FakeBackend(FakeWorld())
    tree = py_trees.trees.BehaviourTree(_Forever(backend))
    result = run_loop(tree, backend, LoopConfig(max_backend_time_s=0.5))
    assert result.status == "TIME_LIMIT"
    assert 0.5 <= result.backend_time_s < 0.5 + 2 * backend.control_period_s
    assert result.ticks == round(result.backend_time_s / backend.control_period_s)
    assert backend.stopped == 1 and sorted(backend.opened) == ["left", "right"]  # halted


def test_tick_limit():
    backend = FakeBackend(FakeWorld())
    tree = py_trees.trees.BehaviourTree(_Forever(backend))
    assert run_loop(tree, backend, LoopConfig(max_ticks=7)).ticks == 7


def test_error_in_a_leaf_halts_and_propagates():
    backend = FakeBackend(FakeWorld())

    class _Boom(py_trees.behaviour.Behaviour):
        def update(self):
            raise RuntimeError("boom")

    tree = py_trees.trees.BehaviourTree(_Boom(name="boom"))
    try:
        run_loop(tree, backend)
    except RuntimeError:
        pass
    else:
        raise AssertionError("expected the error to propagate")
    assert backend.stopped == 1
