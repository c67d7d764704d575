"""The LQR gains of the balancing: solved once per process, the same as a fresh solve."""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_are

from ballcatch.control.lqr_balancing import axis_model, lqr_gains
from ballcatch.control.plate_ball import PlateBallModel


def _design(weight: float):
    A, B = axis_model(PlateBallModel(radius=0.119, rolling=0.6), 9.81, 0.05)
    Q, R = np.diag([1.0, 0.1, weight, 0.01, 10.0, 0.1]), np.diag([0.02, 5.0])
    return A, B, Q, R


def test_cached_gains_are_the_fresh_solution_and_each_call_owns_its_copy():
    A, B, Q, R = _design(0.5)
    expected = np.linalg.solve(R, B.T @ solve_continuous_are(A, B, Q, R))
    first = lqr_gains(A, B, Q, R)
    np.testing.assert_array_equal(first, expected)
    first[:] = 0.0  # a caller that scales its gains in place changes nobody else's
    np.testing.assert_array_equal(lqr_gains(A, B, Q, R), expected)


def test_other_weights_get_other_gains():
    assert not np.array_equal(lqr_gains(*_design(0.5)), lqr_gains(*_design(2.0)))
