import numpy as np
import pytest

from kinematics.errors import ConfigError
from kinematics.spline import CubicPath


def _path(seed=0, n=9, dof=3):
    return CubicPath.through(np.random.default_rng(seed).normal(size=(n, dof)))


def test_passes_through_knots_and_reproduces_lines():
    p = _path()
    u = np.linspace(0, 1, p.knots.shape[0])
    np.testing.assert_allclose(p.evaluate(u), p.knots, atol=1e-12)
    line = CubicPath.through(np.outer(np.linspace(0, 1, 6), [2.0, -1.0]))
    np.testing.assert_allclose(line.evaluate(0.37), [0.74, -0.37], atol=1e-12)
    np.testing.assert_allclose(line.evaluate(0.37, 2), 0.0, atol=1e-9)


def test_derivatives_match_finite_differences_and_are_continuous():
    p = _path(1)
    h = 1e-6
    for u in (0.05, 0.33, 0.61, 0.9):
        for order in (1, 2):
            fd = (p.evaluate(u + h, order - 1) - p.evaluate(u - h, order - 1)) / (2 * h)
            np.testing.assert_allclose(p.evaluate(u, order), fd, rtol=1e-5, atol=1e-5)
    knot = 3 / 8  # an interior knot of the 9-knot path
    for order in (0, 1, 2):
        np.testing.assert_allclose(p.evaluate(knot - 1e-9, order), p.evaluate(knot + 1e-9, order), atol=1e-6)
    np.testing.assert_allclose(p.evaluate([0.0, 1.0], 2), 0.0, atol=1e-9)  # natural ends


def test_bad_input():
    with pytest.raises(ConfigError, match="knots"):
        CubicPath.through(np.zeros((1, 3)))
    with pytest.raises(ConfigError, match="knots"):
        CubicPath.through(np.full((4, 2), np.nan))
    with pytest.raises(ConfigError, match="order"):
        _path().evaluate(0.5, 4)
