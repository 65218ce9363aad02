"""Errors raised by the dry-run world. All derive from ``kinematics.errors.FabricFoldError``."""
from __future__ import annotations

from kinematics.errors import ConfigError, FabricFoldError, TrajectoryRefused


class SimError(FabricFoldError):
    """The simulator cannot do what was asked (bad state, unknown name, physics failure)."""


class UnknownName(SimError, ConfigError):
    """A camera, arm, garment kind or state name is not one the world knows; lists the valid ones."""

    def __init__(self, what: str, name, valid):
        self.what = what
        self.name = name
        self.valid = tuple(valid)
        super().__init__(f"unknown {what} {name!r}; valid: {', '.join(map(str, self.valid))}")


class ClothUnstable(SimError):
    """The cloth exploded (non-finite or far-flung nodes) or fell through the table."""


class BusyError(SimError):
    """A new activity was started while one is in progress (call ``stop`` first)."""


class TrajectoryMismatch(SimError, TrajectoryRefused):
    """A trajectory does not start where the arms are, so following it would jump."""
