"""The paper's recursive least squares, equations (1)-(3).

Free flight without drag (A1): after compensating gravity, each coordinate is linear in time,

    p~_i[k] = p_i[k] - g_i t[k]^2 / 2 = p_i0 + v_i0 t[k]                         (1)

with t measured from the throw trigger t_a. The parameters m_i = [p_i0, v_i0] are estimated
recursively with the regressor R = [1, t]:

    h[k]      = Pi[k] R[k+1] / (1 + R[k+1]^T Pi[k] R[k+1])
    m_i[k+1]  = m_i[k] + h[k] (p~_i[k+1] - R[k+1]^T m_i[k])                      (2)
    Pi[k+1]   = Pi[k] - h[k] R[k+1]^T Pi[k]                                      (3)

The regressor is the same for the three axes, so one gain and one Pi serve them all.

Initialisation (the paper gives none): the first two samples are solved exactly, m from the two
equations and Pi = (sum R R^T)^-1. From then on the recursion *is* batch least squares over all
samples so far, with no prior to forget (tests check this to 1e-9). The residual sum of squares
is kept recursively too, so that the prediction carries a covariance (s^2 Pi per axis).
"""

from __future__ import annotations

import numpy as np

from ballcatch.estimation.prediction import Array, ParabolicPrediction
from ballcatch.perception.measurement import BallMeasurement


class PaperRLS:
    """Recursive least squares of eq. (1)-(3) on the gravity-compensated positions.

    Args:
        gravity: (3,) gravitational acceleration, m/s^2 (e.g. (0, 0, -9.81)).
        t_a: the throw trigger time, s: the time origin of the model.
    """

    name = "rls"

    def __init__(self, gravity: Array, t_a: float) -> None:
        self.gravity = np.asarray(gravity, dtype=float)
        self.t_a = float(t_a)
        self.reset()

    def reset(self) -> None:
        self.m: Array | None = None  # (3, 2): per axis [p_i0, v_i0]
        self.Pi: Array | None = None  # (2, 2)
        self._first: tuple[float, Array] | None = None
        self.n = 0
        self.t_last = -np.inf
        self._rss = np.zeros(3)

    def compensated(self, t: float, position: Array) -> Array:
        """p~ of eq. (1) for a measurement at time t (s since the trigger, not since release)."""
        return np.asarray(position, dtype=float) - 0.5 * self.gravity * t**2

    def update(self, measurement: BallMeasurement) -> bool:
        """Add one measurement (in time order; an older or repeated one is refused)."""
        t_abs = measurement.t_capture
        if t_abs <= self.t_last:
            return False
        t = t_abs - self.t_a
        y = self.compensated(t, measurement.position)
        self.t_last = t_abs
        self.n += 1
        if self.n == 1:
            self._first = (t, y)
            return True
        if self.n == 2:
            t1, y1 = self._first
            R = np.array([[1.0, t1], [1.0, t]])
            self.m = np.linalg.solve(R, np.vstack([y1, y])).T  # exact fit of two samples
            self.Pi = np.linalg.inv(R.T @ R)
            return True
        R = np.array([1.0, t])
        h = self.Pi @ R / (1.0 + R @ self.Pi @ R)
        error = y - self.m @ R  # a priori residual, per axis
        self._rss += error**2 / (1.0 + R @ self.Pi @ R)
        self.m = self.m + np.outer(error, h)  # eq. (2) for the three axes at once
        self.Pi = self.Pi - np.outer(h, R @ self.Pi)  # eq. (3)
        return True

    @property
    def ready(self) -> bool:
        return self.n >= 2

    def prediction(self) -> ParabolicPrediction | None:
        """The drag-free trajectory of the current estimate; None before two measurements."""
        if not self.ready:
            return None
        covariance = None
        if self.n > 2:
            s2 = self._rss / (self.n - 2)  # residual variance per axis
            covariance = s2[:, None, None] * self.Pi[None]
        return ParabolicPrediction(
            t0=self.t_a,
            p0=self.m[:, 0],
            v0=self.m[:, 1],
            gravity=self.gravity,
            t_ref=self.t_last,
            parameter_covariance=covariance,
        )


def batch_least_squares(gravity: Array, t_a: float, times: Array, positions: Array) -> Array:
    """The batch solution (3, 2) of eq. (1) over all samples: the reference for the tests."""
    t = np.asarray(times, dtype=float) - t_a
    y = np.asarray(positions, dtype=float) - 0.5 * np.outer(t**2, gravity)
    R = np.column_stack([np.ones_like(t), t])
    solution, *_ = np.linalg.lstsq(R, y, rcond=None)
    return solution.T
