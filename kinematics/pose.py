"""Rigid poses in the world frame (metres, rotation matrices)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kinematics.errors import ConfigError

_EYE3 = np.eye(3)


def _as_vec3(v) -> np.ndarray:
    # ConfigError is a ValueError too, so callers catching ValueError keep working.
    try:
        a = np.asarray(v, dtype=float).reshape(3)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"pose position must be 3 numbers, got {v!r}") from exc
    if not np.isfinite(a).all():
        raise ConfigError(f"pose position must be finite, got {a}")
    return a


@dataclass(frozen=True)
class Pose:
    """A 6D pose: ``position_m`` (3,) in metres and ``rotation`` (3, 3) orthonormal, both in world."""

    position_m: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self):
        object.__setattr__(self, "position_m", _as_vec3(self.position_m))
        try:
            r = np.asarray(self.rotation, dtype=float).reshape(3, 3)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"pose rotation must be a 3x3 matrix, got {self.rotation!r}") from exc
        # hand-rolled checks: Poses are built thousands of times per plan, np.allclose/det dominate
        ortho_err = float(np.abs(r @ r.T - _EYE3).max())
        if not ortho_err <= 1e-6:  # also catches NaN/inf
            raise ConfigError("pose rotation must be a finite orthonormal 3x3 matrix")
        det = (r[0, 0] * (r[1, 1] * r[2, 2] - r[1, 2] * r[2, 1]) - r[0, 1] * (r[1, 0] * r[2, 2] - r[1, 2] * r[2, 0])
               + r[0, 2] * (r[1, 0] * r[2, 1] - r[1, 1] * r[2, 0]))
        if det < 0:
            raise ConfigError("pose rotation must be a proper rotation (det +1), got a reflection")
        object.__setattr__(self, "rotation", r)

    @property
    def matrix(self) -> np.ndarray:
        """Homogeneous 4x4 transform world <- frame."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.position_m
        return m

    @staticmethod
    def from_matrix(m) -> "Pose":
        m = np.asarray(m, dtype=float)
        return Pose(m[:3, 3], m[:3, :3])


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
