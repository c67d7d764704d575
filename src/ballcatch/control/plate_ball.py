"""The ball on the plate: a sphere rolling on a plate that translates and tilts.

Plate frame: origin O at the centre of the plate's top surface, z along its normal. The ball
(radius r_b, mass m, inertia J = c m r_b^2 about its centre, c = 2/3 hollow or 2/5 solid)
rolls without slipping; its centre is at r = (x, y, r_b). The plate moves with the specific
force f = g - a_O of its origin, angular velocity w and angular acceleration alpha (all in the
plate frame). In the plate frame (the rotating-frame terms -alpha x r - w x (w x r) - 2 w x v
acting on the ball's centre) and with the rolling constraint, the ball's acceleration along
the plate is

    a_x = k (f_x + rot_x) - r_b (1 - k) alpha_y,
    a_y = k (f_y + rot_y) + r_b (1 - k) alpha_x,

with k = 1 / (1 + c) (`rolling`) and rot = -alpha x r - w x (w x r) - 2 w x v; the rolling
friction of the contact (MuJoCo's, a torque mu_r N) adds -k mu_r f_n / r_b along v.

**Linearised** about a level plate pressed with f_n (f = (0, 0, -f_n)), for a balancing motion
that tilts the plate by the small angle phi (the tilt that sends the ball towards +axis: phi_x
= delta_y, phi_y = -delta_x for a plate rotation delta) about a pivot at height h above O, and
translates it by s along the plate:

    x'' = k f_n phi + (k h - r_b) phi'' - k s''.

About the plate surface (h = 0) the tilt's own acceleration pushes the ball the wrong way
first: x / phi = (k f_n - r_b s^2) / s^2 has a zero at +sqrt(k f_n / r_b) (7.0 rad/s for the
basketball), the non-minimum-phase zero that limits the PD law's gains. Turning the plate about
the point h* = r_b / k above its surface (`PlateBallModel.free_pivot`, 0.198 m for the
basketball) cancels it: x'' = k f_n phi - k s'', a double integrator in each axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ballcatch.ball import inertia_factor
from ballcatch.robot.kinematics import Array


def rolling_factor(hollow: bool) -> float:
    """k = 1 / (1 + J / (m r^2)) of a rolling ball: 3/5 hollow (thin shell), 5/7 solid."""
    return 1.0 / (1.0 + inertia_factor(hollow))


@dataclass(frozen=True)
class PlateBallModel:
    """A ball rolling on a moving plate (module docstring).

    Attributes:
        radius: r_b, m.
        rolling: k = 1 / (1 + J / (m r_b^2)).
        rolling_friction: MuJoCo's rolling friction mu_r, m (0: none).
    """

    radius: float
    rolling: float
    rolling_friction: float = 0.0

    @property
    def free_pivot(self) -> float:
        """h* = r_b / k, m: the pivot height above the plate surface at which a tilt's angular
        acceleration does not move the ball (the non-minimum-phase zero cancelled)."""
        return self.radius / self.rolling

    def acceleration(
        self,
        position: Array,
        velocity: Array,
        specific_force: Array,
        omega: Array | None = None,
        alpha: Array | None = None,
    ) -> Array:
        """The ball's acceleration (2,) along the plate, m/s^2, relative to the plate.

        Args:
            position, velocity: (2,) the ball centre's x, y on the plate (m) and their rates.
            specific_force: (3,) f = g - a_O of the plate origin, plate frame, m/s^2.
            omega, alpha: (3,) the plate's angular velocity (rad/s) and acceleration (rad/s^2),
                plate frame (zero if not given).
        """
        k, rb = self.rolling, self.radius
        # plain floats: numpy's per-call cost on 3-vectors is most of this at 1 kHz (the
        # same operations, element by element, as the vector form of the module docstring)
        w = (0.0, 0.0, 0.0) if omega is None else floats3(omega)
        al = (0.0, 0.0, 0.0) if alpha is None else floats3(alpha)
        f = floats3(specific_force)
        x, y = _floats2(position)
        vx, vy = _floats2(velocity)
        r, v = (x, y, rb), (vx, vy, 0.0)
        # rot = -alpha x r - w x (w x r) - 2 w x v
        turn, spin, coriolis = (
            cross_floats(al, r),
            cross_floats(w, cross_floats(w, r)),
            cross_floats(w, v),
        )
        rot = [-turn[i] - spin[i] - 2.0 * coriolis[i] for i in range(3)]
        tilting = rb * (1.0 - k)
        a_x = k * (f[0] + rot[0]) + tilting * -al[1]
        a_y = k * (f[1] + rot[1]) + tilting * al[0]
        speed = float(np.hypot(vx, vy))
        pressing = -(f[2] + rot[2])
        if self.rolling_friction > 0.0 and speed > 1e-6 and pressing > 0.0:
            drag = k * self.rolling_friction * pressing / rb
            a_x -= drag * vx / speed
            a_y -= drag * vy / speed
        return np.array([a_x, a_y])

    def linear(self, normal_accel: float, pivot_height: float) -> Array:
        """One axis of the linearised model: x'' = k f_n phi + (k h - r_b) phi'' - k s''.

        Returns the coefficients (k f_n, k h - r_b, -k) of (phi, phi'', s''), 1/s^2, m, -,
        for the pressing specific force f_n (m/s^2) and pivot height h (m)."""
        k = self.rolling
        return np.array([k * normal_accel, k * pivot_height - self.radius, -k])

    def simulate(
        self,
        t: Array,
        position: Array,
        velocity: Array,
        specific_force: Array,
        omega: Array,
        alpha: Array,
    ) -> tuple[Array, Array]:
        """Integrate the ball on the plate along a given plate motion (semi-implicit Euler at
        the sample times ``t`` (n,)): specific_force, omega, alpha (n, 3) plate frame. Returns
        positions and velocities (n, 2)."""
        n = len(t)
        p = np.zeros((n, 2))
        v = np.zeros((n, 2))
        p[0], v[0] = position, velocity
        for i in range(n - 1):
            dt = t[i + 1] - t[i]
            a = self.acceleration(p[i], v[i], specific_force[i], omega[i], alpha[i])
            v[i + 1] = v[i] + dt * a
            p[i + 1] = p[i] + dt * v[i + 1]
        return p, v


def floats3(v: Array) -> tuple[float, float, float]:
    """A 3-vector's elements as Python floats (their arithmetic costs less than numpy's)."""
    if isinstance(v, np.ndarray):
        x, y, z = v.tolist()
        return float(x), float(y), float(z)  # (an integer array's too)
    return float(v[0]), float(v[1]), float(v[2])


def cross_floats(a: tuple, b: tuple) -> tuple[float, float, float]:
    """a x b of two 3-vectors as float tuples (`ballcatch.vector3.cross`'s arithmetic)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _floats2(v: Array) -> tuple[float, float]:
    if isinstance(v, np.ndarray):
        x, y = v.tolist()
        return float(x), float(y)
    return float(v[0]), float(v[1])
