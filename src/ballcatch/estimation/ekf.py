"""A drag-aware extended Kalman filter for the ball in flight (beyond the paper).

State x = [p (3), v (3)] in the world frame; dynamics with gravity and quadratic drag,

    p' = v,    v' = g - k |v| v + w,      w: white acceleration noise (spin, model error)

propagated between measurements with one RK4 step and the linearised transition matrix; the
measurement is the triangulated position, z = p + n. Each innovation is gated by its Mahalanobis
distance (chi-square with 3 degrees of freedom): a measurement beyond the gate is refused and
counted, and the filter notes how many were refused in a row (several in a row mean the model no
longer fits: the ball has bounced). The filter keeps its prior, innovation and covariance
inspectable after every update, in the style of filterpy.

Initialisation: the first ``init_samples`` measurements are fitted by least squares with the
drag-free model (the paper's eq. 1, drag is negligible over 20 ms) to get the state at the last
of them, with that fit's covariance; the filter runs from there.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

try:  # numpy's private gufunc module (numpy 1.x and 2.x); np.linalg.solve if it moves
    from numpy.linalg import _umath_linalg
except ImportError:  # pragma: no cover - another numpy
    _umath_linalg = None

from ballcatch.estimation import ekf_kernels
from ballcatch.estimation.prediction import Array, DragPrediction
from ballcatch.perception.measurement import BallMeasurement

#: chi-square 3 dof, 99.9 %: the default gate.
CHI2_3DOF_999 = 16.266


def _solve(S: Array, b: Array) -> Array:
    """``np.linalg.solve(S, b)`` of a float (3, 3) S and b (3,) or (3, n): numpy's own LAPACK
    gufunc called directly (the same routine, hence the same bits, without the wrapper's few
    microseconds). A singular S gives NaNs here (the caller asks `np.linalg.solve` again, which
    raises)."""
    if _umath_linalg is None:  # pragma: no cover - another numpy
        return np.linalg.solve(S, b)
    gufunc = _umath_linalg.solve1 if b.ndim == 1 else _umath_linalg.solve
    return gufunc(S, b, signature="dd->d")


@functools.cache
def _identity(n: int) -> Array:
    """The (n, n) identity, made once per size (read-only: every prediction uses it)."""
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


def _norm(v: Array) -> float:
    """|v| of a vector, as ``np.linalg.norm`` computes it (the square root of v . v), without
    its generic machinery."""
    return math.sqrt(v.dot(v))


def _jacobian_reference(speed_v: Array, k: float, n: int) -> Array:
    """d (p', v') / d x (n, n) at the mean velocity ``speed_v`` (3,) of a step, drag constant
    k (1/m); with n = 7 (`DragEstimatingEKF`) k's column d v' / d k = -|v| v."""
    speed = _norm(speed_v)
    A = np.zeros((n, n))
    A[:3, 3:6] = _identity(3)
    if speed > 0:
        A[3:6, 3:6] = -k * (speed * _identity(3) + np.outer(speed_v, speed_v) / speed)
    if n == 7:
        A[3:6, 6] = -_norm(speed_v) * speed_v
    return A


def predict_reference(
    x: Array, P: Array, gravity: Array, k: float, dt: float, noise: tuple[float, ...]
) -> tuple[Array, Array]:
    """The filter's prediction over dt (s), in numpy (`ekf_kernels.predict` is its compiled
    form): RK4 of the mean (p, v) of the state x (n,) under a = g - k |v| v (a state beyond
    (p, v) carried as it is), the covariance P (n, n) through the linearised transition
    Phi = I + A dt + (A dt)^2 / 2 plus the process noise ``noise = (pp, pv, vv, walk)`` (the
    white-acceleration blocks of each axis; with n = 7 the random walk of k)."""

    def accel(v: Array) -> Array:
        return gravity - k * _norm(v) * v

    p, v = x[:3], x[3:6]
    k1p, k1v = v, accel(v)
    k2p, k2v = v + 0.5 * dt * k1v, accel(v + 0.5 * dt * k1v)
    k3p, k3v = v + 0.5 * dt * k2v, accel(v + 0.5 * dt * k2v)
    k4p, k4v = v + dt * k3v, accel(v + dt * k3v)
    p_new = p + dt / 6 * (k1p + 2 * k2p + 2 * k3p + k4p)
    v_new = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    n = x.size
    Ah = _jacobian_reference(0.5 * (v + v_new), k, n) * dt
    Phi = _identity(n) + Ah + Ah @ Ah / 2
    Q = np.zeros((n, n))
    pp, pv, vv, walk = noise
    for i in range(3):
        Q[i, i], Q[i, i + 3], Q[i + 3, i], Q[i + 3, i + 3] = pp, pv, pv, vv
    P_new = Phi @ P @ Phi.T + Q
    if n == 7:
        P_new[6, 6] += walk
    return np.concatenate([p_new, v_new, x[6:]]), P_new


def correct_reference(
    x: Array, P: Array, gain_t: Array, innovation: Array, R: Array
) -> tuple[Array, Array]:
    """The filter's correction by a position innovation (3,), in numpy (`ekf_kernels.correct`
    is its compiled form): x (n,) + K innovation and the Joseph form
    (I - K H) P (I - K H)^T + K R K^T of P (n, n), the gain K = gain_t^T (n, 3), R (3, 3)."""
    K = gain_t.T
    I_KH = _identity(x.size).copy()
    I_KH[:, :3] -= K
    return x + K @ innovation, I_KH @ P @ I_KH.T + K @ R @ K.T


@dataclass(frozen=True)
class EKFParameters:
    """Tuning of `DragEKF`.

    Attributes:
        drag_k: k of a = g - k|v|v, 1/m (0.0215 for the basketball).
        measurement_std: (3,) std of the measured position per axis, m.
        accel_noise: white acceleration noise density, m/s^2/sqrt(Hz) (model error, spin).
        gate_chi2: Mahalanobis gate on the innovation, squared.
        init_samples: measurements used to initialise the state.
    """

    drag_k: float
    measurement_std: tuple[float, float, float] = (0.002, 0.006, 0.002)
    accel_noise: float = 0.5
    gate_chi2: float = CHI2_3DOF_999
    init_samples: int = 3


class DragEKF:
    """Extended Kalman filter with quadratic drag; see the module docstring.

    Args:
        gravity: (3,) m/s^2.
        params: tuning (drag constant, noise, gate).
    """

    name = "drag_ekf"

    def __init__(self, gravity: Array, params: EKFParameters) -> None:
        self.gravity = np.array(gravity, dtype=float)  # (its own: the kernels take it)
        self.params = params
        self.R = np.diag(np.square(params.measurement_std))
        ekf_kernels.warm_up()
        self.reset()

    def reset(self) -> None:
        self.x: Array | None = None
        self.P: Array | None = None
        self.t: float | None = None
        self.n = 0
        self.rejected = 0
        self.rejected_in_a_row = 0
        self.innovation: Array | None = None
        self.mahalanobis2: float | None = None
        self._init: list[BallMeasurement] = []

    @property
    def ready(self) -> bool:
        return self.x is not None

    # ---- model ---------------------------------------------------------------------------
    def _noise(self, dt: float) -> tuple[float, float, float, float]:
        """The process noise of an interval of dt (s): the white-acceleration blocks
        q [[dt^3/3, dt^2/2], [., dt]] of (p, v) per axis, and the random walk of a state
        beyond (p, v) (none here: 0)."""
        q = self.params.accel_noise**2
        return q * dt**3 / 3, q * dt**2 / 2, q * dt, 0.0

    def _propagate(self, dt: float) -> None:
        """RK4 of the mean over dt, the covariance through the linearised transition with the
        white acceleration noise on (p, v) (`predict_reference`, compiled)."""
        self.x, self.P = ekf_kernels.predict(
            self.x, self.P, self.gravity, self._drag_k(), dt, self._noise(dt)
        )

    def _initialise(self) -> None:
        samples = self._init
        t_last = samples[-1].t_capture
        t = np.array([m.t_capture for m in samples]) - t_last
        y = np.array([m.position for m in samples]) - 0.5 * np.outer(t**2, self.gravity)
        R = np.column_stack([np.ones_like(t), t])
        solution, *_ = np.linalg.lstsq(R, y, rcond=None)  # (2, 3): p and v at t_last
        cov = np.linalg.inv(R.T @ R)  # per unit measurement variance
        variances = np.square(self.params.measurement_std)
        self.x = np.concatenate([solution[0], solution[1]])
        self.P = np.zeros((6, 6))
        for i in range(3):
            block = cov * variances[i]
            self.P[np.ix_([i, i + 3], [i, i + 3])] = block
        self.t = t_last

    def _constrain(self) -> None:
        """Project the state back into its admissible set after an update (none here)."""

    # ---- interface -----------------------------------------------------------------------
    def start_from(self, t: float, x: Array, P: Array) -> None:
        """Start from a prior instead of fitting the first measurements: the state x (6,)
        (position, velocity) at time t with covariance P (6, 6) (after a planned impact, the
        impact model's prediction of the ball leaving the plate)."""
        self.reset()
        self.x = np.asarray(x, dtype=float).copy()
        self.P = np.asarray(P, dtype=float).copy()
        self.t = float(t)

    def update(self, measurement: BallMeasurement) -> bool:
        """Predict to the measurement's capture time and correct; False if the measurement is
        refused (older than the state, or outside the gate)."""
        t = measurement.t_capture
        if self.x is None:
            if self._init and t <= self._init[-1].t_capture:
                return False
            self._init.append(measurement)
            if len(self._init) >= self.params.init_samples:
                self._initialise()
            self.n += 1
            return True
        if t <= self.t:
            return False
        x_saved, P_saved = self.x, self.P  # (the kernels make new arrays)
        self._propagate(t - self.t)
        innovation = measurement.position - self.x[:3]
        S = self.P[:3, :3] + self.R
        d2 = float(innovation.dot(_solve(S, innovation)))
        if not math.isfinite(d2):
            d2 = float(innovation @ np.linalg.solve(S, innovation))  # (raises if S is singular)
        self.innovation, self.mahalanobis2 = innovation, d2
        if d2 > self.params.gate_chi2:
            self.x, self.P = x_saved, P_saved  # refused: keep the state as it was
            self.rejected += 1
            self.rejected_in_a_row += 1
            return False
        gain_t = _solve(S, self.P[:3, :])  # (3, n) = (P H^T S^-1)^T
        self.x, self.P = ekf_kernels.correct(self.x, self.P, gain_t, innovation, self.R)
        self._constrain()
        self.t = t
        self.n += 1
        self.rejected_in_a_row = 0
        return True

    def prediction(self, horizon: float = 2.5) -> DragPrediction | None:
        """The predicted flight from the current state, with its covariance."""
        if self.x is None:
            return None
        return DragPrediction(
            t0=self.t,
            p0=self.x[:3],
            v0=self.x[3:6],
            gravity=self.gravity,
            drag_k=self._drag_k(),
            state_covariance=self.P[:6, :6].copy(),
            accel_noise=self.params.accel_noise,
            horizon=horizon,
        )

    def _drag_k(self) -> float:
        """The drag constant the filter's dynamics and its prediction fly with, 1/m: the
        configured one."""
        return self.params.drag_k


#: Upper bound of the estimated drag constant, 1/m: a table-tennis ball (2.7 g, r = 20 mm,
#: C_d = 0.5) has k ~ 0.14; nothing thrown at the robot has more.
DRAG_K_MAX = 0.2


@dataclass(frozen=True)
class DragKParameters(EKFParameters):
    """Tuning of `DragEstimatingEKF` (on top of `EKFParameters`; ``drag_k`` is the prior mean).

    Attributes:
        drag_k_std: prior std of k, 1/m (default: equal to the prior mean, so that 0.5x lies at
            -0.5 sigma and 2x at +1 sigma).
        drag_k_noise: random walk of k, 1/m/sqrt(s) (k is a constant; a little walk keeps the
            filter from becoming overconfident about it).
        drag_k_max: upper bound of k, 1/m (lower bound 0).
    """

    drag_k_std: float | None = None
    drag_k_noise: float = 1e-4
    drag_k_max: float = DRAG_K_MAX


class DragEstimatingEKF(DragEKF):
    """`DragEKF` whose state also carries the drag constant: x = [p (3), v (3), k].

    k' = 0 plus a small random walk; the drag term's Jacobian with respect to k is -|v| v. The
    prior on k is the configured ball's constant with std ``drag_k_std``; after each update k is
    clamped to [0, drag_k_max]. k is estimated directly (not log k): the measurement model is
    linear in k (a = g - k |v| v), so the EKF's linearisation is exact in k, and the prior std
    of one k0 keeps the clamp at 0 rarely active (0 is 1 sigma below the prior).

    The prediction it hands out is a `DragPrediction` with the estimated k and the (6, 6)
    position-velocity block of the covariance (the spread due to k's uncertainty is not
    propagated into the predicted covariance).
    """

    name = "drag_ekf_k"

    def __init__(self, gravity: Array, params: DragKParameters) -> None:
        k_std = params.drag_k_std
        if k_std is None:
            k_std = max(params.drag_k, 1e-3)
        self.k_std = float(k_std)
        super().__init__(gravity, params)

    @property
    def drag_k(self) -> float:
        """The current estimate of k (the prior before the filter has started), 1/m."""
        return self.params.drag_k if self.x is None else float(self.x[6])

    def _noise(self, dt: float) -> tuple[float, float, float, float]:
        """As `DragEKF._noise`, with k's random walk over dt."""
        return (*super()._noise(dt)[:3], self.params.drag_k_noise**2 * dt)

    def _with_k_prior(self, x: Array, P: Array) -> tuple[Array, Array]:
        x7 = np.concatenate([x, [self.params.drag_k]])
        P7 = np.zeros((7, 7))
        P7[:6, :6] = P
        P7[6, 6] = self.k_std**2
        return x7, P7

    def _initialise(self) -> None:
        super()._initialise()
        self.x, self.P = self._with_k_prior(self.x, self.P)

    def _constrain(self) -> None:
        self.x[6] = min(max(self.x[6], 0.0), self.params.drag_k_max)

    def start_from(self, t: float, x: Array, P: Array) -> None:
        """As `DragEKF.start_from` with a (6,) state and (6, 6) covariance (k from the prior),
        or a (7,) state and (7, 7) covariance."""
        x, P = np.asarray(x, dtype=float), np.asarray(P, dtype=float)
        if x.size == 6:
            x, P = self._with_k_prior(x, P)
        super().start_from(t, x, P)

    def _drag_k(self) -> float:
        """The estimated drag constant, 1/m (the prediction's uncertainty leaves k's out)."""
        return float(self.x[6])
