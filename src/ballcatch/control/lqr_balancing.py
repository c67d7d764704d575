"""Model-based balancing: LQR on the ball-on-plate model, with tilt and, near the rim, translation.

Per plate axis (the two decouple in the linear model, `plate_ball`), the state is

    z = (x, v, phi, phi', s, s')

with x, v the ball on the plate (m, m/s), phi the balancing tilt (rad, the one that sends the
ball towards +axis) and s the plate's balancing shift along the axis (m). The commands are the
tilt's and the shift's accelerations u = (phi'', s''): their weights in the cost bound the
plate's angular acceleration, which matters twice: the arm follows it only with a lag, and the
plate's inertia times the part of it that the controller mispredicts reads as a ball off centre
in the F/T estimate (about 0.3 mm per rad/s^2 in the plant). With the tilt turned about the
model's free pivot (h = r_b / k above the surface) its acceleration does not push the ball:

    x'' = k f_n phi + (k h - r_b) phi'' - k s''.

`lqr_gains` solves the continuous algebraic Riccati equation (scipy) for u = -K z. Two gain
sets are designed: at the centre a shift costs much, so the plate only tilts; near the rim (|p|
beyond ``rim_from``) shifting is cheap, and the plate also slides under the ball, which acts
without the tilt's lag. The gains are blended between the two over ``rim_from``..``rim_full``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_are

from ballcatch.control import plate_kernels
from ballcatch.control.plate_ball import PlateBallModel
from ballcatch.robot.kinematics import Array


@dataclass(frozen=True)
class LQRWeights:
    """State and command weights of the balancing LQR.

    Attributes:
        position: on x, 1/m^2. velocity: on v, s^2/m^2. tilt: on phi, 1/rad^2.
        tilt_rate: on phi', s^2/rad^2. shift: on s, 1/m^2. shift_rate: on s', s^2/m^2.
        tilt_command: on phi'', s^4/rad^2.
        shift_command: on s'' at the centre, s^4/m^2. shift_command_rim: near the rim.
    """

    position: float = 1000.0
    velocity: float = 40.0
    tilt: float = 1.0
    tilt_rate: float = 0.1
    shift: float = 50.0
    shift_rate: float = 1.0
    tilt_command: float = 0.002
    shift_command: float = 100.0
    shift_command_rim: float = 0.05


def axis_model(
    model: PlateBallModel, normal_accel: float, pivot_height: float
) -> tuple[Array, Array]:
    """The linear model of one axis (module docstring): A (6, 6), B (6, 2) for the state
    (x, v, phi, phi', s, s') and the commands (phi'', s'')."""
    c_phi, c_alpha, c_shift = model.linear(normal_accel, pivot_height)
    A = np.zeros((6, 6))
    B = np.zeros((6, 2))
    A[0, 1] = A[2, 3] = A[4, 5] = 1.0
    A[1, 2] = c_phi
    B[1] = [c_alpha, c_shift]
    B[3, 0] = B[5, 1] = 1.0
    return A, B


def lqr_gains(A: Array, B: Array, Q: Array, R: Array) -> Array:
    """K (m, n) of the continuous LQR u = -K z (scipy's CARE).

    The gains of equal matrices are solved once per process (every episode of a campaign
    designs the same two); each call returns its own copy."""
    key = tuple((m.shape, np.ascontiguousarray(m, dtype=float).tobytes()) for m in (A, B, Q, R))
    return _cached_gains(key, A, B, Q, R).copy()


_GAINS: dict[tuple, Array] = {}  # lqr_gains' solutions, by the bytes of (A, B, Q, R)


def _cached_gains(key: tuple, A: Array, B: Array, Q: Array, R: Array) -> Array:
    if key not in _GAINS:
        if len(_GAINS) >= 64:  # a sweep over weights: keep the table small
            _GAINS.clear()
        P = solve_continuous_are(A, B, Q, R)
        _GAINS[key] = np.linalg.solve(R, B.T @ P)
    return _GAINS[key]


class LQRBalancer:
    """The balancing commands of the module docstring.

    Args:
        model: the ball on the plate.
        normal_accel: f_n of the design (gravity for a level plate at rest), m/s^2.
        max_tilt_accel: rad/s^2, bound of |phi''| (both axes together); max_shift_accel: m/s^2.
        weights: the LQR weights.
        pivot_height: h, m, above the plate surface (the model's free pivot by default).
        rim_from, rim_full: the ball's distance from the plate centre (m) where the rim gains
            begin to blend in and where they are in full.
    """

    def __init__(
        self,
        model: PlateBallModel,
        normal_accel: float,
        max_tilt_accel: float,
        max_shift_accel: float,
        weights: LQRWeights = LQRWeights(),
        pivot_height: float | None = None,
        rim_from: float = 0.08,
        rim_full: float = 0.12,
    ) -> None:
        self.model = model
        self.pivot_height = model.free_pivot if pivot_height is None else pivot_height
        self.max_tilt_accel, self.max_shift_accel = max_tilt_accel, max_shift_accel
        self.rim_from, self.rim_full = rim_from, rim_full
        A, B = axis_model(model, normal_accel, self.pivot_height)
        w = weights
        Q = np.diag([w.position, w.velocity, w.tilt, w.tilt_rate, w.shift, w.shift_rate])
        self.A, self.B = A, B
        self.K_centre = lqr_gains(A, B, Q, np.diag([w.tilt_command, w.shift_command]))
        self.K_rim = lqr_gains(A, B, Q, np.diag([w.tilt_command, w.shift_command_rim]))
        self._blended: tuple[float, Array] = (math.nan, self.K_centre)

    def rim_share(self, position: Array) -> float:
        """0 at the centre, 1 near the rim: the weight of the rim gains."""
        x, y = np.asarray(position, dtype=float).tolist()
        r = math.sqrt(x * x + y * y)
        return min(max((r - self.rim_from) / (self.rim_full - self.rim_from), 0.0), 1.0)

    def gains(self, share: float) -> Array:
        """K (2, 6): the centre and rim gains blended by ``share`` (`rim_share`)."""
        if share != self._blended[0]:  # (the same share as last time: most periods)
            self._blended = (share, (1.0 - share) * self.K_centre + share * self.K_rim)
        return self._blended[1]

    def command(self, state: Array) -> tuple[Array, Array]:
        """The tilt's (2,) rad/s^2 and the shift's (2,) m/s^2 accelerations for the per-axis
        states (2, 6)."""
        if plate_kernels.HAVE_BLAS:  # (compiled: the same blend, numpy's product, bounds)
            gains, rim = (self.K_centre, self.K_rim), (self.rim_from, self.rim_full)
            bounds = (self.max_tilt_accel, self.max_shift_accel)
            t_x, t_y, s_x, s_y = plate_kernels.lqr_command(state, *gains, rim, *bounds)
            return np.array([t_x, t_y]), np.array([s_x, s_y])
        K = self.gains(self.rim_share(state[:, 0]))
        u = -state @ K.T  # (2, 2): per axis (phi'', s'')
        return _bounded(u[:, 0], self.max_tilt_accel), _bounded(u[:, 1], self.max_shift_accel)


def _bounded(vector: Array, bound: float) -> Array:
    x, y = vector.tolist()
    norm = math.sqrt(x * x + y * y)  # (np.linalg.norm's arithmetic, without its call)
    return vector * (bound / norm) if norm > bound else vector
