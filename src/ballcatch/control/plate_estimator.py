"""Where the ball is on the plate: a multi-rate Kalman filter fusing F/T and vision.

Two sensors see the ball on the plate:

* the **F/T contact point** (`balancing.ball_on_plate`), every control period (1 kHz), without
  delay, but with the sensor's bias (a drift of a few mN m reads as a millimetre off) and the
  errors of the plate's own inertial loads;
* the **stereo cameras** (150 Hz), unbiased, but each measurement arrives ``latency`` after its
  exposure, and its world position becomes a plate position only through the plate's pose at
  the exposure (from the encoders then).

State, per plate axis: position p (m), velocity v (m/s) and the F/T estimate's bias b (m):
six in all, the two axes independent. Prediction uses the ball-on-plate model's acceleration
(`plate_ball.PlateBallModel`) for the commanded plate motion as a known input plus white
acceleration noise; b is a random walk. An F/T reading measures p + b, a camera p.

A delayed camera measurement is fused at its exposure time and the filter replays what came
after it (the stored inputs and F/T readings) up to now: exact for the linear filter, and
cheap (the latency spans about ten control periods).

The filter's arithmetic runs in the compiled `plate_kernels.kalman_step`, the same operations
in the same order as the numpy of `predict_reference` and `update_reference` (the readable
form, and the tests' reference).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from ballcatch.control import plate_kernels
from ballcatch.robot.kinematics import Array

_H_FT = (1.0, 0.0, 1.0)  # an F/T reading: p + b
_H_VISION = (1.0, 0.0, 0.0)  # a camera: p


@dataclass(frozen=True)
class PlateFilterNoise:
    """The filter's noise model.

    Attributes:
        accel: white acceleration noise of the ball on the plate, m/s^2/sqrt(Hz).
        bias_walk: random walk of the F/T estimate's bias, m/sqrt(s).
        ft: std of one F/T contact-point estimate, m.
        bias: prior std of the F/T bias, m.
    """

    accel: float = 0.3
    bias_walk: float = 0.002
    ft: float = 0.003
    bias: float = 0.003


@dataclass
class _Step:
    """One control period in the replay history: time, the posterior after it, the input
    acceleration (2,) used from it to the next, and its F/T reading (2,) or None."""

    t: float
    x: Array  # (2, 3)
    P: Array  # (2, 3, 3)
    u: Array
    ft: Array | None
    ft_std: float


class PlateBallFilter:
    """Multi-rate Kalman filter for the ball on the plate (module docstring).

    Args:
        noise: the noise model.
        history: how far back (s) a delayed measurement may reach.
    """

    def __init__(self, noise: PlateFilterNoise, history: float = 0.1) -> None:
        self.noise = noise
        self.history = history
        self.x: Array | None = None  # (2, 3): per axis (p, v, b)
        self.P: Array | None = None
        self.t: float | None = None
        self._steps: deque[_Step] = deque()
        self.vision_updates = 0
        self.ft_updates = 0
        plate_kernels.warm_up()

    @property
    def started(self) -> bool:
        return self.x is not None

    @property
    def position(self) -> Array:
        """(2,) m, plate x and y."""
        return self.x[:, 0].copy()

    @property
    def velocity(self) -> Array:
        """(2,) m/s."""
        return self.x[:, 1].copy()

    @property
    def bias(self) -> Array:
        """(2,) the F/T estimate's bias, m."""
        return self.x[:, 2].copy()

    def covariance(self, axis: int) -> Array:
        """(3, 3) covariance of (p, v, b) along plate axis 0 (x) or 1 (y)."""
        return self.P[axis].copy()

    def start(
        self, t: float, position: Array, velocity: Array, position_std: float, velocity_std: float
    ) -> None:
        """Begin at time t (s) from a position (2,) m and velocity (2,) m/s with their std."""
        self.x = np.zeros((2, 3))
        self.x[:, 0], self.x[:, 1] = position, velocity
        self.P = np.zeros((2, 3, 3))
        self.P[:] = np.diag([position_std**2, velocity_std**2, self.noise.bias**2])
        self.t = t
        self._steps.clear()
        self._steps.append(_Step(t, self.x.copy(), self.P.copy(), np.zeros(2), None, 0.0))

    # ---- the two measurement streams -------------------------------------------------------
    def step(self, t: float, accel: Array, ft: Array | None, ft_std: float | None = None) -> None:
        """One control period: predict to t (s) with the input acceleration (2,) m/s^2 that
        held since the last step, then fuse the F/T contact point (2,) m (None: the ball does
        not press on the plate) with std ``ft_std`` (default the noise model's)."""
        if self.x is None:
            raise RuntimeError("PlateBallFilter.step before start")
        accel = np.asarray(accel, dtype=float)
        std = self.noise.ft if ft_std is None else float(ft_std)
        self._steps[-1].u = accel
        self._advance(t - self.t, accel, ft, std)
        if ft is not None:
            self.ft_updates += 1
        self.t = t
        # (the kernel returns new arrays: the history may keep these without a copy)
        self._steps.append(_Step(t, self.x, self.P, accel, ft, std))
        while len(self._steps) > 2 and self._steps[1].t < t - self.history:
            self._steps.popleft()

    def vision(self, t_capture: float, position: Array, covariance: Array) -> bool:
        """Fuse a camera measurement of the ball's position on the plate (2,) m with its
        covariance (2, 2) m^2, exposed at ``t_capture`` (s, at or before the filter's time):
        the filter goes back to the exposure and replays. False if it is older than the
        history or the filter has not started."""
        if self.x is None or not self._steps or t_capture < self._steps[0].t:
            return False
        steps = list(self._steps)
        t_capture = min(t_capture, self.t)
        i = max(j for j, s in enumerate(steps) if s.t <= t_capture)
        self.x, self.P = steps[i].x, steps[i].P
        # the axes are kept independent: the cross-covariance is dropped
        variance = np.array([covariance[0][0], covariance[1][1]], dtype=float)
        self._kalman(t_capture - steps[i].t, steps[i].u, _H_VISION, position, variance)
        t_now = t_capture
        for j in range(i + 1, len(steps)):  # replay: input of the interval before, F/T reading
            self._advance(steps[j].t - t_now, steps[j - 1].u, steps[j].ft, steps[j].ft_std)
            steps[j].x, steps[j].P = self.x, self.P
            t_now = steps[j].t
        if i == len(steps) - 1:  # the exposure is the newest step's time
            steps[i].x, steps[i].P = self.x, self.P
        self.vision_updates += 1
        return True

    # ---- the filter --------------------------------------------------------------------------
    def _advance(self, dt: float, accel: Array, ft: Array | None, std: float) -> None:
        """Predict by dt (s) with the input accel (2,), then fuse the F/T reading ft (2,) m
        (if any) of std ``std`` m."""
        variance = None if ft is None else np.array([std**2, std**2])
        self._kalman(dt, accel, _H_FT, ft, variance)

    def _kalman(
        self, dt: float, accel: Array, H: tuple, z: Array | None, variance: Array | None
    ) -> None:
        """Predict by dt (s) with accel (2,), then fuse z (2,) = H x per axis with variance
        (2,) (z None: predict only): `plate_kernels.kalman_step`."""
        q = process_noise(self.noise, dt) if dt > 0.0 else (0.0, 0.0, 0.0, 0.0)
        fuse = z is not None
        self.x, self.P = plate_kernels.kalman_step(
            self.x, self.P, dt, np.asarray(accel, dtype=float), q, H,
            np.asarray(z, dtype=float) if fuse else _NOTHING,
            np.asarray(variance, dtype=float) if fuse else _NOTHING, fuse,
        )  # fmt: skip


_NOTHING = np.zeros(2)  # (the kernel's z and variance when there is no measurement)


def process_noise(noise: PlateFilterNoise, dt: float) -> tuple[float, float, float, float]:
    """(Q_pp, Q_pv, Q_vv, Q_bb): the process noise of one axis over dt (s), white acceleration
    noise integrated twice and the bias's random walk (m^2, m^2/s, m^2/s^2, m^2)."""
    qa, qb = noise.accel**2, noise.bias_walk**2
    return qa * dt**3 / 3.0, qa * dt**2 / 2.0, qa * dt, qb * dt


def predict_reference(
    x: Array, P: Array, dt: float, accel: Array, noise: PlateFilterNoise
) -> tuple[Array, Array]:
    """The prediction of both axes by dt (s) > 0 in numpy: state x (2, 3), covariance
    P (2, 3, 3), input acceleration accel (2,) m/s^2 (the reference of the kernel)."""
    F = np.array([[1.0, dt, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    G = np.array([0.5 * dt * dt, dt, 0.0])
    q_pp, q_pv, q_vv, q_bb = process_noise(noise, dt)
    Q = np.array([[q_pp, q_pv, 0.0], [q_pv, q_vv, 0.0], [0.0, 0.0, q_bb]])
    return x @ F.T + np.outer(accel, G), F @ P @ F.T + Q


def update_reference(
    x: Array, P: Array, axis: int, H: Array, z: float, variance: float
) -> tuple[Array, Array]:
    """The fusion of a scalar measurement z = H (p, v, b) with ``variance`` into one axis, in
    numpy, the covariance in Joseph form: new x (2, 3), P (2, 3, 3) (the kernel's reference)."""
    x, P = x.copy(), P.copy()
    H = np.asarray(H, dtype=float)
    Pa, xa = P[axis], x[axis]
    S = float(H @ Pa @ H) + variance
    K = (Pa @ H) / S
    innovation = z - float(H @ xa)
    x[axis] = xa + K * innovation
    I_KH = np.eye(3) - np.outer(K, H)
    P[axis] = I_KH @ Pa @ I_KH.T + variance * np.outer(K, K)  # Joseph form
    return x, P
