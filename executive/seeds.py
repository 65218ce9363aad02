"""The one place that says which seeds tune and which seeds report.

Parameters are chosen on the development seeds only; the evaluation seeds are run to report a
result, never to pick a default. Seeds 1000-1024 tuned earlier defaults, so they count as neither.
Every record names the split of its seeds (``split_of``), so a reader can tell a tuning run from
a reported one.
"""
from __future__ import annotations

from collections.abc import Iterable

DEVELOPMENT_SEEDS = range(2000, 3000)
EVALUATION_SEEDS = range(9000, 9025)

DEVELOPMENT = "development"
EVALUATION = "evaluation"
UNASSIGNED = "unassigned"


def split_of(seed: int) -> str:
    """``"development"``, ``"evaluation"`` or ``"unassigned"`` (neither range)."""
    if seed in DEVELOPMENT_SEEDS:
        return DEVELOPMENT
    if seed in EVALUATION_SEEDS:
        return EVALUATION
    return UNASSIGNED


def split_of_all(seeds: Iterable[int]) -> str:
    """The split a set of seeds belongs to; ``"mixed"`` when they span more than one."""
    splits = {split_of(s) for s in seeds}
    if not splits:
        return UNASSIGNED
    return splits.pop() if len(splits) == 1 else "mixed"


def development_seeds(n: int, start: int = DEVELOPMENT_SEEDS.start) -> list[int]:
    """``n`` consecutive development seeds from ``start``; refuses to run past the range."""
    seeds = list(range(start, start + n))
    if not seeds or seeds[0] not in DEVELOPMENT_SEEDS or seeds[-1] not in DEVELOPMENT_SEEDS:
        raise ValueError(f"{n} seeds from {start} leave the development range "
                         f"{DEVELOPMENT_SEEDS.start}-{DEVELOPMENT_SEEDS.stop - 1}")
    return seeds
