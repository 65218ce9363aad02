"""Natural cubic spline through equally spaced samples of a vector path q(u), u in [0, 1].

Used to turn the IK samples of a Cartesian line into a C2 joint path whose derivatives bound the
time scaling. Natural end conditions (q'' = 0 at both ends) suit rest-to-rest motion: the time
scaling starts and ends at zero path speed, so end curvature only costs a little acceleration.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics.errors import ConfigError


@dataclass(frozen=True)
class CubicPath:
    """``knots`` (N, dof) at u = 0, 1/(N-1), ..., 1 and their second derivatives ``m`` (N, dof)."""

    knots: np.ndarray
    m: np.ndarray

    @staticmethod
    def through(knots) -> "CubicPath":
        y = np.asarray(knots, dtype=float)
        if y.ndim != 2 or y.shape[0] < 2 or not np.all(np.isfinite(y)):
            raise ConfigError(f"spline needs >= 2 finite knots of shape (N, dof), got {y.shape}")
        n = y.shape[0]
        h = 1.0 / (n - 1)
        m = np.zeros_like(y)
        if n > 2:
            # interior equations: m[i-1] + 4 m[i] + m[i+1] = 6 (y[i-1] - 2 y[i] + y[i+1]) / h^2
            a = 4.0 * np.eye(n - 2) + np.eye(n - 2, k=1) + np.eye(n - 2, k=-1)
            rhs = 6.0 * (y[:-2] - 2.0 * y[1:-1] + y[2:]) / (h * h)
            m[1:-1] = np.linalg.solve(a, rhs)
        y.setflags(write=False)
        m.setflags(write=False)
        return CubicPath(y, m)

    @property
    def dof(self) -> int:
        return self.knots.shape[1]

    def evaluate(self, u, order: int = 0) -> np.ndarray:
        """Value (order 0) or derivative d^order q / du^order (1..3) at ``u`` (scalar or (K,)).
        Returns (dof,) for scalar ``u``, else (K, dof). ``u`` is clamped to [0, 1]."""
        scalar = np.ndim(u) == 0
        uu = np.clip(np.atleast_1d(np.asarray(u, dtype=float)), 0.0, 1.0)
        n = self.knots.shape[0]
        h = 1.0 / (n - 1)
        i = np.minimum((uu / h).astype(int), n - 2)
        b = (uu - i * h)[:, None]  # distance from the left knot
        a = h - b  # distance to the right knot
        y0, y1 = self.knots[i], self.knots[i + 1]
        m0, m1 = self.m[i], self.m[i + 1]
        if order == 0:
            out = (m0 * a ** 3 + m1 * b ** 3) / (6 * h) + (y0 / h - m0 * h / 6) * a + (y1 / h - m1 * h / 6) * b
        elif order == 1:
            out = (-m0 * a ** 2 + m1 * b ** 2) / (2 * h) - (y0 / h - m0 * h / 6) + (y1 / h - m1 * h / 6)
        elif order == 2:
            out = (m0 * a + m1 * b) / h
        elif order == 3:
            out = np.broadcast_to((m1 - m0) / h, b.shape[:1] + (self.dof,)).copy()
        else:
            raise ConfigError(f"spline derivative order must be 0..3, got {order}")
        return out[0] if scalar else out
