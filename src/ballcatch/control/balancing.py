"""Balancing the ball on the plate from the force/torque sensor (paper III-C.3).

The paper estimates the ball's position on the plate from the F/T sensor, not from vision (the
plate occludes the ball), and tilts the plate to keep it near the centre; its details are in
its reference [20]. This module holds what we built for it.

**Estimate** (`ball_on_plate`). The sensor reads the wrench that the flange side exerts on the
plate side, in the sensor frame. For the plate of mass m_p (centre of mass c) moving with
acceleration a_p, the ball's contact force on the plate and its moment about the sensor origin are

    F_b = m_p (a_p - g) - F_meas,   M_b = -tau_meas - m_p c x (g - a_p) + I alpha + w x I w,

all in the sensor frame (I the plate's inertia about its centre of mass, w and alpha its
angular velocity and acceleration, from the controller's reference). The contact point
r = (x, y, h) lies on the plate's top surface (h above the sensor origin) and M_b = r x F_b,
so

    x = (h F_b,x - M_b,y) / F_b,z,     y = (M_b,x + h F_b,y) / F_b,z,

valid while the ball presses on the plate (-F_b,z above a threshold). The ball's centre lies
above the contact point along the normal, so (x, y) is also the ball's position on the plate.
Its velocity comes from a first-order low-pass filter and a filtered difference.

**Control law** (`BalancingController`). A ball rolling without slipping on the plate
accelerates along it at k (f_t) where f = g - a_p is the specific force of the plate frame, f_t
its part along the plate, and k = 1 / (1 + I / (m r^2)) (3/5 for a hollow ball, 5/7 for a solid
one). We want the PD behaviour a_ball = -k_p p - k_d v, so the plate is tilted by the small
rotation delta (about the plate's x and y axes) that changes f_t by what is missing:

    f_n (delta_y, -delta_x) = a_ball / k - f_t,

f_n = -f . n > 0 being the pressing part. The tilt is limited to ``max_tilt`` and applied about
the plate centre, so the plate's position does not change (`plate_balancer` turns it into joint
offsets). This is the earlier law (``[catching] balancing = "pd"``); the default is the LQR of
`lqr_balancing`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ballcatch.control.plate_ball import cross_floats, floats3
from ballcatch.robot import Robot
from ballcatch.robot.kinematics import Array


@dataclass(frozen=True)
class BallOnPlate:
    """The F/T estimate of the ball on the plate: position (2,) in the plate's x/y axes, m;
    pressing force (N, > 0 while the ball lies on the plate)."""

    position: Array
    normal_force: float


def ball_on_plate(
    robot: Robot,
    force: Array,
    torque: Array,
    gravity_sensor: Array,
    accel_sensor: Array,
    omega_sensor: Array | None = None,
    alpha_sensor: Array | None = None,
) -> BallOnPlate:
    """The ball's contact point on the plate from one F/T reading (see the module docstring).

    Args:
        robot: the plate's mass, centre of mass, inertia and surface in the sensor frame.
        force, torque: (3,) the sensor reading (N, N m), sensor frame.
        gravity_sensor: (3,) gravity in the sensor frame, m/s^2.
        accel_sensor: (3,) the plate's linear acceleration in the sensor frame, m/s^2.
        omega_sensor, alpha_sensor: (3,) the plate's angular velocity (rad/s) and acceleration
            (rad/s^2) in the sensor frame; with them the plate's own rotational inertia is
            taken out of the torque (I alpha + omega x I omega): a tilting plate's inertia
            would otherwise read as a ball off centre (0.87 N m at 100 rad/s^2, 14 cm for a
            basketball's weight).
    """
    F_b, M_b = ball_wrench(
        robot, force, torque, gravity_sensor, accel_sensor, omega_sensor, alpha_sensor
    )
    return contact_point(F_b, M_b, float(robot.plate_surface[2]))


def ball_wrench(
    robot: Robot,
    force: Array,
    torque: Array,
    gravity_sensor: Array,
    accel_sensor: Array,
    omega_sensor: Array | None = None,
    alpha_sensor: Array | None = None,
) -> tuple[Array, Array]:
    """The ball's force (3,) N and moment (3,) N m on the plate about the sensor origin, sensor
    frame: the reading with the plate's own weight and inertia taken out (`ball_on_plate`)."""
    # on plain floats (numpy's per-call cost on 3-vectors), element by element as the vector
    # form reads; the inertia's products stay numpy's (their sums' order)
    m_p = robot.plate_mass
    g, a = floats3(gravity_sensor), floats3(accel_sensor)
    f, tau = floats3(force), floats3(torque)
    specific = (g[0] - a[0], g[1] - a[1], g[2] - a[2])
    arm = cross_floats(floats3(robot.plate_com), specific)
    F_b = [-m_p * specific[i] - f[i] for i in range(3)]
    M_b = [-tau[i] - m_p * arm[i] for i in range(3)]
    if alpha_sensor is not None:
        inertia = robot.plate_inertia
        w = np.zeros(3) if omega_sensor is None else np.asarray(omega_sensor, dtype=float)
        I_alpha = floats3(inertia @ alpha_sensor)
        gyro = cross_floats(floats3(w), floats3(inertia @ w))
        M_b = [M_b[i] + I_alpha[i] + gyro[i] for i in range(3)]
    return np.array(F_b), np.array(M_b)


def contact_point(F_b: Array, M_b: Array, h: float) -> BallOnPlate:
    """Where a force F_b (3,) with moment M_b (3,) about the sensor origin meets the plate
    surface h (m) above it: the ball's contact point, and how hard it presses (N)."""
    (F_x, F_y, F_z), (M_x, M_y, _) = floats3(F_b), floats3(M_b)
    pressing = -F_z
    if pressing <= 1e-9:
        return BallOnPlate(np.zeros(2), pressing)
    x = (h * F_x - M_y) / F_z
    y = (M_x + h * F_y) / F_z
    return BallOnPlate(np.array([x, y]), pressing)


@dataclass(frozen=True)
class BalancingGains:
    """kp (1/s^2), kd (1/s): the wanted ball dynamics a = -kp p - kd v on the plate;
    max_tilt (rad); rolling: k = 1 / (1 + I / (m r^2)) of the ball."""

    kp: float
    kd: float
    max_tilt: float
    rolling: float


class BalancingController:
    """Ball position filter and the tilt law of the module docstring.

    Args:
        gains: the control law's gains and limits.
        filter_hz: cut-off of the position low-pass, Hz.
        velocity_filter_hz: cut-off of the low-pass on the position's difference quotient
            that gives the velocity, Hz (default: filter_hz).
        contact_force: least pressing force (N) for the estimate to count.
    """

    def __init__(
        self,
        gains: BalancingGains,
        filter_hz: float,
        contact_force: float,
        velocity_filter_hz: float | None = None,
    ) -> None:
        self.gains = gains
        self.filter_hz = filter_hz
        self.velocity_filter_hz = filter_hz if velocity_filter_hz is None else velocity_filter_hz
        self.contact_force = contact_force
        self.position: Array | None = None
        self.velocity = np.zeros(2)
        self._t: float | None = None

    def reset(self) -> None:
        self.position, self.velocity, self._t = None, np.zeros(2), None

    def observe(self, t: float, estimate: BallOnPlate) -> bool:
        """Filter one estimate taken at time t (s); False (and nothing changes) while the ball
        does not press on the plate."""
        if estimate.normal_force < self.contact_force:
            return False
        if self.position is None or self._t is None:
            self.position, self._t = estimate.position.copy(), t
            return True
        dt = t - self._t
        if dt <= 0.0:
            return True
        alpha = 1.0 - np.exp(-2.0 * np.pi * self.filter_hz * dt)
        beta = 1.0 - np.exp(-2.0 * np.pi * self.velocity_filter_hz * dt)
        previous = self.position
        self.position = previous + alpha * (estimate.position - previous)
        self.velocity += beta * ((self.position - previous) / dt - self.velocity)
        self._t = t
        return True

    def tilt(self, specific_force_plate: Array) -> Array:
        """The balancing rotation (3,) in the plate frame (about its x and y axes), rad, for
        the plate's specific force g - a_p (3,) in the plate frame; zero without an
        estimate."""
        if self.position is None:
            return np.zeros(3)
        g = self.gains
        f_n = -float(specific_force_plate[2])
        if f_n <= 1e-6:
            return np.zeros(3)
        wanted = -g.kp * self.position - g.kd * self.velocity
        missing = wanted / g.rolling - specific_force_plate[:2]
        delta = np.array([-missing[1], missing[0], 0.0]) / f_n
        norm = float(np.linalg.norm(delta))
        if norm > g.max_tilt:
            delta *= g.max_tilt / norm
        return delta
