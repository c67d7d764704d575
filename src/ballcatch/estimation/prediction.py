"""Predicted ball trajectories: what the estimators hand to the planner.

A `BallPrediction` answers the planner's questions about the ball's future: its position,
velocity and acceleration at any time (vectorised over times), the position covariance where
the estimator has one, when it reaches a height or a plane, and where it is inside a region.
`ParabolicPrediction` is the drag-free flight of the paper's assumption A1 (closed form);
`DragPrediction` integrates quadratic drag (RK4 with the state-transition matrix, so that the
covariance is propagated along).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from ballcatch import kernels

Array = NDArray[np.float64]

#: Sampling step (s) used to bracket crossings before refining them with a root finder.
_BRACKET_STEP = 0.01


def _bounds(t: Array, empty: float) -> tuple[float, float]:
    """The least and greatest of times t (n,) (NaN if one is), (empty, empty) if n = 0."""
    return (t.min(), t.max()) if t.size else (empty, empty)


class BallPrediction(ABC):
    """A predicted free flight, valid from ``t_ref`` (the time of the latest information, s)."""

    t_ref: float
    gravity: Array  # (3,) m/s^2

    @abstractmethod
    def state(self, t: Array | float) -> tuple[Array, Array, Array]:
        """Position (m), velocity (m/s), acceleration (m/s^2) at times ``t``: each (..., 3)."""

    def position(self, t: Array | float) -> Array:
        return self.state(t)[0]

    def velocity(self, t: Array | float) -> Array:
        return self.state(t)[1]

    def acceleration(self, t: Array | float) -> Array:
        return self.state(t)[2]

    def covariance(self, t: float) -> Array | None:
        """(3, 3) position covariance at ``t`` (m^2), or None if the estimator has none."""
        return None

    def restarted(self, t0: float, p0: Array, v0: Array, horizon: float = 1.5) -> BallPrediction:
        """The same flight model from another state (position p0 (3,), velocity v0 (3,) at
        t0): the ball's flight after a planned impact. No covariance."""
        raise NotImplementedError

    def time_at_plane(
        self, point: Array, normal: Array, t_from: float | None = None, horizon: float = 2.0
    ) -> float | None:
        """First time in [t_from, t_from + horizon] at which the ball centre crosses the plane
        through ``point`` with ``normal`` from its positive side to its negative side; None if
        it does not."""
        point, normal = np.asarray(point, float), np.asarray(normal, float)
        t0 = self.t_ref if t_from is None else t_from

        def side(t: float) -> float:
            return float((self.position(t) - point) @ normal)

        times = np.arange(t0, t0 + horizon + 1e-12, _BRACKET_STEP)
        values = (self.position(times) - point) @ normal
        crossing = np.nonzero((values[:-1] > 0.0) & (values[1:] <= 0.0))[0]
        if not len(crossing):
            return None
        k = int(crossing[0])
        if values[k + 1] == 0.0:
            return float(times[k + 1])
        return float(brentq(side, times[k], times[k + 1], xtol=1e-7))  # 0.1 us: < 1 um

    def time_at_height(
        self, z: float, t_from: float | None = None, horizon: float = 2.0
    ) -> float | None:
        """First time the ball centre comes down through height ``z`` (m); None if not."""
        return self.time_at_plane([0.0, 0.0, z], [0.0, 0.0, 1.0], t_from, horizon)

    def inside_region(
        self,
        lower: Array,
        upper: Array,
        t_from: float | None = None,
        horizon: float = 2.0,
        dt: float = 0.002,
    ) -> tuple[Array, Array]:
        """Times (m,) and positions (m, 3) every ``dt`` s at which the ball centre lies inside
        the axis-aligned box [lower, upper] (m): the candidate catch points."""
        t0 = self.t_ref if t_from is None else t_from
        times = np.arange(t0, t0 + horizon + 1e-12, dt)
        positions = self.position(times)
        inside = np.all((positions >= lower) & (positions <= upper), axis=1)
        return times[inside], positions[inside]


class ParabolicPrediction(BallPrediction):
    """Drag-free flight p(t) = p0 + v0 (t - t0) + g (t - t0)^2 / 2 (assumption A1).

    Attributes:
        t0: time of the reference state, s; p0, v0: (3,) position and velocity there.
        t_ref: time of the latest measurement used.
        parameter_covariance: optional (3, 2, 2) covariance of [p_i0, v_i0] per axis.
    """

    def __init__(
        self,
        t0: float,
        p0: Array,
        v0: Array,
        gravity: Array,
        t_ref: float | None = None,
        parameter_covariance: Array | None = None,
    ):
        self.t0 = float(t0)
        self.p0 = np.asarray(p0, dtype=float)
        self.v0 = np.asarray(v0, dtype=float)
        self.gravity = np.asarray(gravity, dtype=float)
        self.t_ref = self.t0 if t_ref is None else float(t_ref)
        self.parameter_covariance = parameter_covariance

    def state(self, t: Array | float) -> tuple[Array, Array, Array]:
        s = np.asarray(t, dtype=float)[..., None] - self.t0
        p = self.p0 + self.v0 * s + 0.5 * self.gravity * s**2
        v = self.v0 + self.gravity * s
        return p, v, np.broadcast_to(self.gravity, p.shape).copy()

    def restarted(self, t0, p0, v0, horizon=1.5) -> ParabolicPrediction:
        return ParabolicPrediction(t0, p0, v0, self.gravity)

    def covariance(self, t: float) -> Array | None:
        if self.parameter_covariance is None:
            return None
        r = np.array([1.0, t - self.t0])
        return np.diag([r @ self.parameter_covariance[i] @ r for i in range(3)])

    def time_at_height(
        self, z: float, t_from: float | None = None, horizon: float = 2.0
    ) -> float | None:
        """Closed form: the later root of the height quadratic, if within the horizon."""
        t_start = self.t_ref if t_from is None else t_from
        a, b, c = 0.5 * self.gravity[2], self.v0[2], self.p0[2] - z
        if abs(a) < 1e-12:
            return super().time_at_height(z, t_from, horizon)
        disc = b * b - 4 * a * c
        if disc < 0.0:
            return None
        roots = sorted(((-b + s * math.sqrt(disc)) / (2 * a)) for s in (1.0, -1.0))
        for s in roots:
            t = self.t0 + s
            descending = b + 2 * a * s <= 0.0
            if descending and t_start <= t <= t_start + horizon:
                return float(t)
        return None


class DragPrediction(BallPrediction):
    """Flight under gravity and quadratic drag, a = g - k |v| v, from a state at ``t0``.

    The trajectory is integrated with fixed-step RK4 (20 ms, a compiled kernel: a few
    microseconds for the 2.5 s default horizon; against 2.5 ms steps the positions differ by
    less than 0.01 um) on first use; queries between the steps use cubic Hermite
    interpolation (position and velocity are both known at the steps; the interpolation error is
    below a micrometre). With ``state_covariance`` (6, 6) of [p, v] at t0 the position covariance
    is propagated linearly along the same steps, plus the white-acceleration process noise
    ``accel_noise`` (m/s^2/sqrt(Hz)) the estimator assumes; that table is only built when a
    covariance is asked for.
    """

    STEP = 0.02

    def __init__(
        self,
        t0: float,
        p0: Array,
        v0: Array,
        gravity: Array,
        drag_k: float,
        state_covariance: Array | None = None,
        accel_noise: float = 0.0,
        horizon: float = 2.5,
        t_ref: float | None = None,
    ):
        self.t0 = float(t0)
        self.p0 = np.asarray(p0, dtype=float)
        self.v0 = np.asarray(v0, dtype=float)
        self.gravity = np.asarray(gravity, dtype=float)
        self.drag_k = float(drag_k)
        self.state_covariance = state_covariance
        self.accel_noise = float(accel_noise)
        self.horizon = float(horizon)
        self.t_ref = self.t0 if t_ref is None else float(t_ref)
        self._states: tuple[Array, Array, Array] | None = None
        self._covariances: Array | None = None

    # -- integration -------------------------------------------------------------------------
    def _integrate(self) -> tuple[Array, Array, Array]:
        n = math.ceil(self.horizon / self.STEP)
        out = kernels.drag_flight(
            kernels.dense(self.p0),
            kernels.dense(self.v0),
            kernels.dense(self.gravity),
            float(self.drag_k),
            float(self.STEP),
            n,
        )
        times = self.t0 + self.STEP * np.arange(n + 1)
        self._gravity_c = kernels.dense(self.gravity)
        return times, np.ascontiguousarray(out[:, :3]), np.ascontiguousarray(out[:, 3:])

    def _lookup(self) -> tuple[Array, Array, Array]:
        if self._states is None:
            self._states = self._integrate()
        return self._states

    def _jacobian(self, v: Array) -> Array:
        speed = np.linalg.norm(v)
        A = np.zeros((6, 6))
        A[:3, 3:] = np.eye(3)
        if speed > 0.0:
            A[3:, 3:] = -self.drag_k * (speed * np.eye(3) + np.outer(v, v) / speed)
        return A

    def _covariance_table(self) -> Array:
        if self._covariances is None:
            times, _, vs = self._lookup()
            h = self.STEP
            q = self.accel_noise**2
            Q = np.zeros((6, 6))
            Q[:3, :3] = q * h**3 / 3 * np.eye(3)
            Q[:3, 3:] = Q[3:, :3] = q * h**2 / 2 * np.eye(3)
            Q[3:, 3:] = q * h * np.eye(3)
            covs = np.empty((len(times), 6, 6))
            covs[0] = self.state_covariance
            for i in range(len(times) - 1):
                Ah = self._jacobian(0.5 * (vs[i] + vs[i + 1])) * h
                Phi = np.eye(6) + Ah + Ah @ Ah / 2 + Ah @ Ah @ Ah / 6
                covs[i + 1] = Phi @ covs[i] @ Phi.T + Q
            self._covariances = covs
        return self._covariances

    def state(self, t: Array | float) -> tuple[Array, Array, Array]:
        times, ps, vs = self._lookup()
        t = np.asarray(t, dtype=float)
        flat = t.reshape(-1)
        start, end = self.t0 - 1e-12, times[-1] + 1e-12
        low, high = (float(t), float(t)) if t.ndim == 0 else _bounds(flat, start)
        if not (start <= low and high <= end):  # (with a NaN: the comparisons decide)
            if np.any(t < start) or np.any(t > end):
                raise ValueError(
                    f"t: the prediction covers [{self.t0:.3f}, {times[-1]:.3f}] s, got "
                    f"{np.min(t):.3f}..{np.max(t):.3f}"
                )
        if not (flat.flags.c_contiguous and flat.flags.writeable):
            flat = kernels.dense(flat)
        P, V, A = kernels.hermite_flight(
            flat, self.t0, self.STEP, ps, vs, self._gravity_c, self.drag_k
        )
        shape = (*t.shape, 3)
        return P.reshape(shape), V.reshape(shape), A.reshape(shape)

    def restarted(self, t0, p0, v0, horizon=1.5) -> DragPrediction:
        return DragPrediction(t0, p0, v0, self.gravity, self.drag_k, horizon=horizon)

    def covariance(self, t: float) -> Array | None:
        if self.state_covariance is None:
            return None
        covs = self._covariance_table()
        i = min(max(round((t - self.t0) / self.STEP), 0), len(covs) - 1)
        return covs[i][:3, :3].copy()

    def time_at_plane(self, point, normal, t_from=None, horizon=2.0):
        t_from = self.t_ref if t_from is None else t_from
        horizon = min(horizon, self.t0 + self.horizon - t_from)
        return super().time_at_plane(point, normal, t_from, horizon)

    def inside_region(self, lower, upper, t_from=None, horizon=2.0, dt=0.002):
        t_from = self.t_ref if t_from is None else t_from
        horizon = min(horizon, self.t0 + self.horizon - t_from)
        return super().inside_region(lower, upper, t_from, horizon, dt)
