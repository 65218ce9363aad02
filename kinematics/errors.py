"""Error types shared by every layer.

Lives in the bottom layer so that skills, perception, trees and the executive can all
raise and catch the same root type without importing upward.
"""
from __future__ import annotations


class FabricFoldError(Exception):
    """Root of every error FabricFold raises on purpose (bad input, unreachable goal, ...)."""


class ConfigError(FabricFoldError, ValueError):
    """A configuration value or argument is out of its valid range."""


class UnreachablePose(FabricFoldError):
    """No joint configuration places the tool at the requested pose."""

    def __init__(self, arm: str, target_m, residual_m: float, detail: str = ""):
        self.arm = arm
        self.target_m = target_m
        self.residual_m = float(residual_m)
        msg = f"{arm} arm cannot reach tool position {list(map(lambda v: round(float(v), 3), target_m))} m" \
              f" (best residual {self.residual_m * 1000:.1f} mm)"
        super().__init__(msg + (f": {detail}" if detail else ""))


class TrajectoryRefused(FabricFoldError):
    """A planned trajectory violates joint limits or clearance and will not be executed."""


class PerceptionError(FabricFoldError, ValueError):
    """Perception input is unusable (empty mask, NaN depth, wrong image shape, ...)."""


class MissingWeights(FabricFoldError, FileNotFoundError):
    """A learned model's weights file does not exist; the message names the training command."""
