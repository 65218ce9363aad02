"""Executive services built on the scripted tree fakes (tests/trees/fakes.py)."""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "trees"))

from fakes import FakeBackend, FakeWorld, fake_leaves, fake_perception, setup_kwargs  # noqa: E402

from executive.cell import Calibration, Cell  # noqa: E402
from executive.run import Services  # noqa: E402


def fake_services(world: FakeWorld, backend: FakeBackend | None = None, lines: list | None = None) -> Services:
    backend = backend or FakeBackend(world)
    sink = lines if lines is not None else []

    def cell(options, perception):
        return Cell(backend=backend, setup_kwargs=setup_kwargs(world, backend), calibration=Calibration(1000.0),
                    initial_state={"name": options.init, "seed": options.seed, "mesh_coverage": world.coverage})

    return Services(perception=lambda options: fake_perception(world), leaves=lambda: fake_leaves(world),
                    cell=cell, emit=sink.append)
