"""Balancing in the loop: from the catching contact on, keep the ball at the plate's centre.

Every control period `PlateBalancer.offsets` turns the planned joint reference into a balanced
one: it estimates where the ball is on the plate (``[catching] plate_estimator``: the F/T and
camera fusion of `plate_estimator`, or the F/T estimate low-pass filtered), asks the balancing
law (``[catching] balancing``: the LQR of `lqr_balancing`, or the PD law of `balancing`) for a
tilt and a shift of the plate, and adds the joint offsets that turn the plate by that tilt about
the pivot and shift it along its surface: dq = J^-1 [d; R delta] (d the plate centre's
displacement), within the joints' ranges and speeds. A gap of ``bounce_gap`` in the F/T force is
a bounce: the law holds while the ball is in the air and the catcher plans a re-catch. The plate's
own acceleration, which the F/T estimate needs, comes from the encoders. Nothing here reads the
plant. The design and its measurements: docs/catching.md, "After the contact".
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from ballcatch.config import ScenarioConfig
from ballcatch.control import plate_kernels
from ballcatch.control.balancing import (
    BalancingController,
    BalancingGains,
    BallOnPlate,
    ball_on_plate,
    ball_wrench,
    contact_point,
)
from ballcatch.control.lqr_balancing import LQRBalancer, LQRWeights
from ballcatch.control.mount_observer import MountObserver, WrenchFilter
from ballcatch.control.plate_ball import PlateBallModel, cross_floats, rolling_factor
from ballcatch.control.plate_estimator import PlateBallFilter, PlateFilterNoise
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.robot import Robot
from ballcatch.robot.kinematics import Array
from ballcatch.robot.mount import MountParameters
from ballcatch.robot.solver import AnalyticKinematics
from ballcatch.sensors import RobotSensors


@dataclass(frozen=True)
class BalanceSample:
    """One period of balancing, for the record: time (s), the ball's estimated position and
    velocity on the plate (2,) (m, m/s), the tilt phi (2,) rad and shift (2,) m commanded, the
    tilt the plate has (encoders, relative to the plan's orientation) (2,) rad, the estimated
    normal force (N)."""

    t: float
    position: Array
    velocity: Array
    tilt: Array
    shift: Array
    normal_force: float
    tilt_measured: Array


#: How far from the end of its range (rad) `balancing_joints` holds a joint.
RANGE_MARGIN = 0.01


def range_bounds(robot: Robot, q: Array) -> tuple[Array, Array]:
    """The joint angles (n_joints,), (n_joints,) the balancing may command around the plan's q
    (n_joints,): each
    range less `RANGE_MARGIN` (rad) at both ends, but never tighter than q itself (a joint the
    plan leaves within the margin may stay there, not go further), and never past the range's
    ends. The hold of `balancing_joints` and the braking bound of
    `PlateBalancer._within_limits` both use these."""
    return plate_kernels.range_bounds(robot.joint_limits, RANGE_MARGIN, np.asarray(q, float))


def range_bounds_reference(robot: Robot, q: Array) -> tuple[Array, Array]:
    """`range_bounds` in numpy (the reference of its compiled kernel)."""
    low, high = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    return (
        np.clip(np.minimum(low + RANGE_MARGIN, q), low, high),
        np.clip(np.maximum(high - RANGE_MARGIN, q), low, high),
    )


def ft_std_reference(alpha: Array, position_std: float, alpha_std: float) -> float:
    """The std (m) of an F/T contact point: ``position_std`` and ``alpha_std`` (m per rad/s^2)
    times the plate's angular acceleration alpha (3,) rad/s^2 (its inertia's share
    mispredicted), in quadrature (the numpy form of `plate_kernels.ft_std`)."""
    a_x, a_y, a_z = alpha.tolist()
    alpha_norm = math.sqrt(a_x * a_x + a_y * a_y + a_z * a_z)  # (np.linalg.norm's)
    return float(np.hypot(position_std, alpha_std * alpha_norm))


def lqr_state_reference(
    position: Array,
    velocity: Array,
    phi: Array,
    phi_rate: Array,
    shift: Array,
    shift_rate: Array,
    f_ref: Array,
) -> Array:
    """The LQR's per-axis states (2, 6) (x, v, phi, phi', s, s') from the ball's position and
    velocity (2,), the plate's tilt (2,) rad and its rate, the shift (2,) m and its rate: the
    tilt the ball feels, with the plan's specific force f_ref (3,) m/s^2 (plate frame)
    included (phi + f_t / f_n) (the numpy form of `plate_kernels.lqr_state`)."""
    (x, y), (v_x, v_y) = position.tolist(), velocity.tolist()
    (phi_x, phi_y), (rate_x, rate_y) = phi.tolist(), phi_rate.tolist()
    (s_x, s_y), (sd_x, sd_y) = shift.tolist(), shift_rate.tolist()
    f_x, f_y, f_z = f_ref.tolist()
    f_n = -f_z
    felt_x, felt_y = phi_x + f_x / f_n, phi_y + f_y / f_n
    return np.array([[x, v_x, felt_x, rate_x, s_x, sd_x], [y, v_y, felt_y, rate_y, s_y, sd_y]])


def plan_motion_reference(
    J_ref: Array,
    R_ref: Array,
    R_meas: Array,
    qd_d: Array,
    plan_velocity: Array,
    twist: Array,
    gravity: Array,
    dt: float,
) -> tuple[Array, Array, Array]:
    """The plan's plate velocity (3,) m/s (Jacobian J_ref (6, n_joints), joint speeds qd_d),
    its specific force (3,) m/s^2 in the plan's plate frame (R_ref (3, 3); its acceleration
    differenced over dt s since ``plan_velocity``, gravity (3,)), and the balancing tilt of
    the plate (encoders: R_meas (3, 3), twist (6,)) relative to the plan's orientation with
    its rate, rows (2, 2) (phi rad, phi' rad/s) (the numpy form of
    `plate_kernels.plan_motion`)."""
    plan_twist = J_ref @ qd_d
    velocity = plan_twist[:3]
    f_ref = R_ref.T @ (gravity - (velocity - plan_velocity) / dt)
    R_rel = R_ref.T @ R_meas
    d_x = 0.5 * float(R_rel[2, 1] - R_rel[1, 2])
    d_y = 0.5 * float(R_rel[0, 2] - R_rel[2, 0])
    w_meas = R_ref.T @ twist[3:]
    w_plan = R_ref.T @ plan_twist[3:]
    w_rel_x, w_rel_y = float(w_meas[0] - w_plan[0]), float(w_meas[1] - w_plan[1])
    return velocity, f_ref, np.array([[d_y, -d_x], [w_rel_y, -w_rel_x]])


def balancing_twist_reference(R_plate: Array, tilt: Array, shift: Array, h: float) -> Array:
    """The plate's small displacement (6,) (linear m, then rotation rad, world axes) for the
    balancing tilt phi (2,) rad, turned about the pivot h (m) above the plate centre, and the
    shift (2,) m along the plate, R_plate (3, 3) the plate's rotation (the numpy form of the
    compiled `plate_kernels.balancing_twist`)."""
    (phi_x, phi_y), (s_x, s_y) = tilt.tolist(), shift.tolist()
    delta = (-phi_y, phi_x, 0.0)  # plate rotation (x, y, z), plate frame
    turn = cross_floats(delta, (0.0, 0.0, -h))  # (the centre about the pivot)
    displacement = np.array([s_x + turn[0], s_y + turn[1], 0.0 + turn[2]])
    return np.concatenate([R_plate @ displacement, R_plate @ np.array(delta)])


def balancing_joints(
    robot: Robot,
    q: Array,
    R_plate: Array,
    twist: Array,
    bounds: tuple[Array, Array] | None = None,
    J: Array | None = None,
) -> Array:
    """Joint offsets (n_joints,) that move the plate by the small displacement ``twist`` (6,)
    (linear m, then rotation rad, world axes) from configuration q, the turn about the plate's
    normal left free (the plate is round): five conditions on the joints, least norm.

    ``bounds``: the angles (n_joints,), (n_joints,) q + dq stays within (default:
    `range_bounds` of q). A joint whose offset would leave them is held at its bound and the
    other joints do the motion: plans can end with the wrist's joint 5 less than a degree from
    its stop, and clipping it alone would turn the plate about another point than the one asked
    for, or not at all. Where the joints left cannot do the whole motion (a spherical wrist's
    joint 5 held leaves four joints that tilt or move the plate, for five conditions), the tilt
    comes first and the plate centre's displacement is met as nearly as the rest allows
    (`_tilt_first`).
    ``J``: the Jacobian (6, n_joints) at q, if the caller has it."""
    J = robot.jacobian(q) if J is None else J
    A = np.concatenate([J[:3], R_plate[:, :2].T @ J[3:]])  # position and the two tilts
    b = np.concatenate([twist[:3], R_plate[:, :2].T @ twist[3:]])
    low, high = range_bounds(robot, q) if bounds is None else bounds
    n = robot.n_joints
    free = np.ones(n, dtype=bool)
    for k in range(n):
        if k == 0:  # no joint held yet (and most periods none is)
            dq = _tilt_first(A, b)
        else:
            dq[free] = _tilt_first(A[:, free], b - A[:, ~free] @ dq[~free])
        moved = q + dq
        target = np.minimum(np.maximum(moved, low), high)
        held = target != moved if k == 0 else free & (target != moved)
        if not held.any():  # (within the bounds: the clip below would change nothing)
            return target - q
        dq[held] = target[held] - q[held]
        free &= ~held
        if not free.any():
            break
    return np.minimum(np.maximum(q + dq, low), high) - q


def _tilt_first(A: Array, b: Array) -> Array:
    """The least-norm x (n,) with A x = b for the five conditions A (5, n), b (5,) (plate
    centre displacement, rows 0-2; the two tilts, rows 3-4); where the columns cannot meet all
    five (rank < 5), the tilts exactly (least norm) and the displacement in least squares in
    what they leave free (task priority)."""
    x, rank = least_squares(A, b, 1e-9)
    if rank >= 5:
        return x
    tilt, move = A[3:], A[:3]
    tilt_pinv = np.linalg.pinv(tilt, rcond=1e-9)
    x = tilt_pinv @ b[3:]
    free = np.eye(A.shape[1]) - tilt_pinv @ tilt
    return x + np.linalg.pinv(move @ free, rcond=1e-9) @ (b[:3] - move @ x)


def least_squares(A: Array, b: Array, rcond: float) -> tuple[Array, int]:
    """``np.linalg.lstsq(A, b, rcond)``'s least-norm solution x (n,) of A (m, n) x = b (m,) and
    the rank of A: its LAPACK routine (dgelsd, the SVD's) called directly, with the workspace
    sized once per shape; numpy's wrapper costs as much as the solve at these sizes."""
    m, n = A.shape
    rhs = np.zeros(max(m, n))
    rhs[:m] = b
    x, _, rank, info = lapack.dgelsd(A, rhs, *_dgelsd_workspace(m, n, rcond), rcond)
    if info > 0:
        raise np.linalg.LinAlgError("SVD did not converge in Linear Least Squares")
    return x[:n], int(rank)


@functools.cache
def _dgelsd_workspace(m: int, n: int, rcond: float) -> tuple[int, int]:
    work, iwork, _ = lapack.dgelsd_lwork(m, n, 1, rcond)
    return int(work), int(iwork)


class _SecondOrder:
    """A (2,) vector y with its rate: a critically damped second-order filter
    y'' = w^2 (u - y) - 2 w y' (`follow`), or a double integrator of commanded accelerations
    kept within |y| <= bound (`accelerate`)."""

    def __init__(self, hz: float) -> None:
        self.w = 2.0 * np.pi * hz
        self.y, self.rate = np.zeros(2), np.zeros(2)

    def follow(self, u: Array, dt: float) -> None:
        w = self.w
        self.rate = self.rate + dt * (w * w * (u - self.y) - 2.0 * w * self.rate)
        self.y = self.y + dt * self.rate

    def accelerate(self, accel: Array, dt: float, bound: float, brake: float = np.inf) -> None:
        """With ``brake`` (the largest acceleration, > 0), the motion towards the bound is
        slowed in time to stop there at that deceleration (else it stops at the bound at once,
        and what follows y asks for a step of acceleration)."""
        # compiled (numpy's per-call cost on 2-vectors): the operations of the vector form,
        # rate += dt accel; the rate towards the bound braked; y += dt rate; y kept within
        # the bound, its outward rate stopped there
        self.y, self.rate = plate_kernels.second_order_accelerate(
            self.y, self.rate, np.asarray(accel, dtype=float), dt, bound, brake
        )


class PlateBalancer:
    """The balancing loop of one episode (module docstring).

    Args:
        cfg: the scenario (``[catching]`` balancing settings, ball, estimation noise).
        robot: kinematics and the plate's inertial data.
    """

    def __init__(self, cfg: ScenarioConfig, robot: Robot) -> None:
        c = cfg.catching
        self.cfg, self.robot = cfg, robot
        self.dt = 1.0 / cfg.controller.rate_hz
        self.gravity = np.array([0.0, 0.0, -cfg.world.gravity])
        k = rolling_factor(cfg.ball.hollow)
        self.model = PlateBallModel(cfg.ball.radius, k)
        self.pd = BalancingController(
            BalancingGains(c.balance_kp, c.balance_kd, c.max_tilt, k),
            c.ft_filter_hz,
            c.contact_force,
            c.ft_velocity_filter_hz,
        )
        self.lqr = None
        self.pivot_height = 0.0
        if c.balancing == "lqr":
            weights = LQRWeights(
                position=c.lqr_position, velocity=c.lqr_velocity, tilt_command=c.lqr_tilt_command
            )
            self.lqr = LQRBalancer(
                self.model, cfg.world.gravity, c.max_tilt_accel, c.max_shift_accel, weights
            )
            self.pivot_height = self.lqr.pivot_height
        self.filter = None
        if c.plate_estimator == "kalman":
            self.filter = PlateBallFilter(
                PlateFilterNoise(c.plate_accel_noise, 0.002, c.ft_position_std, c.ft_bias_std)
            )
        self.vision_variance = np.diag(np.square(cfg.estimation.measurement_std))
        self.tilt = _SecondOrder(c.tilt_filter_hz)
        self.shift = _SecondOrder(1.0)  # the LQR's shift (integrated, not filtered)
        self.samples: list[BalanceSample] = []
        self.first_estimate: float | None = None
        self.airborne = False  # the ball has left the plate (F/T): a bounce
        self.bounces: list[float] = []  # when each detected bounce left the plate, s
        self._pressed_at: float | None = None
        self._poses: deque[tuple[float, Array, Array]] = deque(maxlen=200)
        self._dq_prev = np.zeros(robot.n_joints)
        self._twist = np.zeros(6)  # the plate's (linear, angular): not per joint
        self._accel = np.zeros(6)
        self._twist_valid = False
        self._plan_velocity = np.zeros(3)
        # the balanced reference's joint speeds stay within these (or the plan's own speed)
        self._speed_bound = c.balance_speed_fraction * robot.velocity_limits
        self.limits = c.balance_limits == "always" or (
            c.balance_limits == "compliant" and cfg.robot.end_effector == "compliant"
        )
        self._brake = np.array(
            np.broadcast_to(np.asarray(cfg.safety.stop_deceleration, float), (robot.n_joints,))
        )
        self.limited_periods = 0  # periods in which the balancing step was scaled down
        # a compliant mount's deflection, from the F/T sensor (`observe_mount`, every period)
        self.mount: MountObserver | None = None
        self.wrench_filter: WrenchFilter | None = None
        # the F/T reading's compiled form calls numpy's BLAS for the inertia's products as
        # numpy would for a C-contiguous inertia
        inertia = robot.plate_inertia
        self._ft_kernel = (
            plate_kernels.HAVE_BLAS and inertia.dtype == np.float64 and inertia.flags.c_contiguous
        )
        self._surface = float(robot.plate_surface[2])
        # the closed-form arm's geometry for the compiled poses and Jacobians (else robot.fk)
        self._geometry = None
        if plate_kernels.HAVE_BLAS and isinstance(robot.kinematics, AnalyticKinematics):
            self._geometry = robot.kinematics.geometry.vector
        if cfg.robot.end_effector == "compliant":
            self.mount = MountObserver(MountParameters.from_config(cfg.robot), cfg.world.gravity)
            self.wrench_filter = WrenchFilter(c.mount_wrench_filter_hz)

    def observe_mount(self, sensors: RobotSensors) -> None:
        """Follow a compliant mount's deflection from this period's F/T reading (called every
        period, before the catch too: the arm's own accelerations load the spring)."""
        if self.mount is not None:
            self.mount.update(self.dt, float(sensors.force[2]))

    # ---- estimate ------------------------------------------------------------------------------
    @property
    def position(self) -> Array | None:
        """The ball's estimated position on the plate (2,) m, or None before an estimate."""
        if self.filter is not None:
            return self.filter.position if self.filter.started else None
        return self.pd.position

    @property
    def velocity(self) -> Array:
        if self.filter is not None:
            return self.filter.velocity if self.filter.started else np.zeros(2)
        return self.pd.velocity

    def on_measurement(self, measurement: BallMeasurement) -> None:
        """A camera measurement of the ball: fused (at its exposure, with the plate's pose from
        the encoders then) once the filter runs."""
        if self.filter is None or not self.filter.started or not self._poses:
            return
        t_capture = measurement.t_capture
        pose = None
        for t, p, R in reversed(self._poses):
            if t <= t_capture + 1e-9:
                pose = (p, R)
                break
        if pose is None:
            return
        p, R = pose
        on_plate = R.T @ (measurement.position - p)
        covariance = (R.T @ self.vision_variance @ R)[:2, :2]
        self.filter.vision(t_capture, on_plate[:2], covariance)

    def _plate_frame(self, R_plate: Array) -> Array:
        """Gravity, the plate's linear and angular acceleration and its angular velocity in
        the plate frame (4, 3), for the plate's rotation R_plate (3, 3) (encoders)."""
        if plate_kernels.HAVE_BLAS:
            return plate_kernels.plate_frame(R_plate, self.gravity, self._accel, self._twist)
        accel, twist = self._accel, self._twist
        return np.array([R_plate.T @ v for v in (self.gravity, accel[:3], accel[3:], twist[3:])])

    def _ft_reading(self, sensors: RobotSensors, R_plate: Array) -> tuple[Array, BallOnPlate]:
        """The `_plate_frame` rows (4, 3) for the plate's rotation R_plate (3, 3) (encoders)
        and the ball's contact point and normal force from this period's F/T reading."""
        if self.wrench_filter is None and self._ft_kernel:  # (the frame and reading compiled)
            robot = self.robot
            frame, x, y, pressing = plate_kernels.ft_reading(
                R_plate, self.gravity, self._accel, self._twist, sensors.force, sensors.torque,
                robot.plate_mass, robot.plate_com, robot.plate_inertia, self._surface,
            )  # fmt: skip
            return frame, BallOnPlate(np.array([x, y]), pressing)
        frame = self._plate_frame(R_plate)  # gravity, a_plate, alpha, omega (plate frame)
        g_plate, a_plate, alpha, omega = frame
        if self.wrench_filter is None:
            reading = ball_on_plate(
                self.robot, sensors.force, sensors.torque, g_plate, a_plate, omega, alpha
            )
            return frame, reading
        # a compliant mount: the contact point from the filtered wrench
        F_b, M_b = ball_wrench(
            self.robot, sensors.force, sensors.torque, g_plate, a_plate, omega, alpha
        )
        wrench = self.wrench_filter.update(self.dt, F_b, M_b)
        return frame, contact_point(*wrench, float(self.robot.plate_surface[2]))

    def _estimate(self, t: float, sensors: RobotSensors, R_plate: Array) -> float:
        """Update the ball's estimate from this period's F/T reading; the normal force, N."""
        frame, reading = self._ft_reading(sensors, R_plate)
        c = self.cfg.catching
        pressing = reading.normal_force >= c.contact_force
        landed = self._track_contact(t, pressing)
        if self.filter is None:
            self.pd.observe(t, reading)
        elif not self.filter.started or landed:
            if pressing:  # (again, after a bounce: from the reading, the velocity kept)
                velocity = self.filter.velocity if landed else np.zeros(2)
                self.filter.start(t, reading.position, velocity, 0.01, 0.3)
        else:
            if self._ft_kernel:
                model = self.model
                a_x, a_y, std = plate_kernels.filter_input(
                    (model.rolling, model.radius, model.rolling_friction), self.filter.x, frame,
                    c.ft_position_std, c.ft_alpha_std,
                )  # fmt: skip
                accel = np.array([a_x, a_y])
            else:
                g_plate, a_plate, alpha, omega = frame
                accel = self.model.acceleration(
                    self.filter.position, self.filter.velocity, g_plate - a_plate, omega, alpha
                )
                std = ft_std_reference(alpha, c.ft_position_std, c.ft_alpha_std)
            self.filter.step(t, accel, reading.position if pressing else None, std)
        if self.first_estimate is None and self.position is not None:
            self.first_estimate = t
        return reading.normal_force

    def _track_contact(self, t: float, pressing: bool) -> bool:
        """Follow the ball's contact with the plate from the F/T normal force: after it first
        pressed, no press for ``bounce_gap`` s is a bounce (`bounces` gets the time it left);
        True in the period it lands again after one."""
        if pressing:
            landed = self.airborne
            self._pressed_at = t
            self.airborne = False
            return landed
        gap = self.cfg.catching.bounce_gap
        if self._pressed_at is not None and not self.airborne and t - self._pressed_at >= gap:
            self.airborne = True
            self.bounces.append(self._pressed_at)
        return False

    # ---- law -------------------------------------------------------------------------------------
    def _law(
        self,
        f_ref: Array,
        measured: tuple[Array, Array],
        estimate: tuple[Array | None, Array] | None = None,
    ) -> None:
        """Move the commanded tilt phi (2,) rad and shift (2,) m on by one period for the ball
        estimate, given the specific force (3,) of the planned plate motion in its frame (the
        plan's own push along the plate is compensated) and the tilt and tilt rate the plate
        has (encoders): the LQR feeds back the tilt there is, not the one commanded, since the
        joints' dry friction holds back small motions (a few mrad), and a law on the commanded
        tilt alone keeps the ball oscillating by 2 mm at 0.8 Hz. ``estimate``: the ball's
        (`position`, `velocity`) if the caller has them."""
        c, dt = self.cfg.catching, self.dt
        position, velocity = (self.position, self.velocity) if estimate is None else estimate
        f_n = -float(f_ref[2])
        if self.airborne:  # the ball is in the air above the plate: hold tilt and shift
            self.tilt.accelerate(-self.tilt.rate / 0.05, dt, c.max_tilt)
            self.shift.accelerate(-self.shift.rate / 0.05, dt, c.max_shift)
            return
        if position is None or f_n <= 1e-6:
            wanted = np.zeros(2)
        elif self.lqr is None:
            self.pd.position, self.pd.velocity = position, velocity
            delta = self.pd.tilt(f_ref)
            wanted = np.array([delta[1], -delta[0]])
        else:
            # per axis (x, v, phi, phi', s, s'), the tilt felt with the plan's included
            shift = (self.shift.y, self.shift.rate)
            brake = self.limits  # (else: stopped at the bounds at once)
            if plate_kernels.HAVE_BLAS:  # (state, command and both integrations compiled)
                lqr = self.lqr
                gains = (lqr.K_centre, lqr.K_rim, lqr.rim_from, lqr.rim_full,
                         lqr.max_tilt_accel, lqr.max_shift_accel)  # fmt: skip
                bounds = (c.max_tilt, c.max_tilt_accel if brake else np.inf,
                          c.max_shift, c.max_shift_accel if brake else np.inf)  # fmt: skip
                tilt = (self.tilt.y, self.tilt.rate)
                law = plate_kernels.lqr_law(
                    (position, velocity), measured, f_ref, tilt, shift, gains, dt, bounds
                )
                self.tilt.y, self.tilt.rate, self.shift.y, self.shift.rate = law
                return
            state = plate_kernels.lqr_state(position, velocity, *measured, *shift, f_ref)
            tilt_accel, shift_accel = self.lqr.command(state)
            self.tilt.accelerate(tilt_accel, dt, c.max_tilt, c.max_tilt_accel if brake else np.inf)
            self.shift.accelerate(
                shift_accel, dt, c.max_shift, c.max_shift_accel if brake else np.inf
            )
            return
        self.tilt.follow(wanted, dt)

    def _within_limits(
        self,
        q_d: Array,
        qd_d: Array,
        R_ref: Array,
        dq: Array,
        before: tuple[Array, Array],
        hold: tuple[Array, Array] | None = None,
        J: Array | None = None,
    ) -> Array:
        """The offsets dq (n_joints,) of this period, their step from the last period's scaled down
        (all joints alike, so that the plate still moves the way the law asked, only less far)
        until no joint of the balanced reference qd_d + step / dt is faster than
        ``balance_speed_fraction`` of its limit, or than the plan's own speed there if that is
        more (the balancing never makes a joint faster than that), and none moves towards the
        end of its range (less the hold margin) faster than it can stop there at its braking
        deceleration (``[safety] stop_deceleration``). A limited step is fed back to the law
        (anti-windup): its tilt and shift become those the scaled offsets give to first order
        (the Jacobian at q_d), their rates those of the step, so that the law does not run
        ahead of the plate. Unchanged (the same array) when nothing is over its limit. Only
        with `limits` (``[catching] balance_limits``). ``hold``: the bounds `balancing_joints`
        held dq within (default `range_bounds` of q_d); ``J``: the Jacobian at q_d, if known."""
        dt = self.dt
        hold_low, hold_high = range_bounds(self.robot, q_d) if hold is None else hold
        speed_test = (dq, self._dq_prev, dt, q_d, qd_d, hold_low, hold_high, self._brake)
        if not plate_kernels.beyond_limits(*speed_test, self._speed_bound):  # (most periods)
            return dq
        rate = (dq - self._dq_prev) / dt
        wanted = qd_d + rate
        low, high = self.robot.joint_limits[:, 0], self.robot.joint_limits[:, 1]
        # towards the bound `balancing_joints` holds a joint at (its range's end less the hold
        # margin, or the plan's angle where the plan goes further) no faster than it can stop
        # there at the joint's braking deceleration; the same bound for both, else a plan
        # ending within the margin, the offsets a little inside it, leaves the joint no motion
        # back towards the plan, and the step scaled down with it moves no joint at all
        q_ref = q_d + self._dq_prev
        brake = self._brake
        up = np.sqrt(2.0 * brake * np.maximum(hold_high - q_ref, 0.0))
        down = np.sqrt(2.0 * brake * np.maximum(q_ref - hold_low, 0.0))
        upper = np.maximum(np.minimum(self._speed_bound, up), qd_d)
        lower = np.minimum(np.maximum(-self._speed_bound, -down), qd_d)
        over = (wanted > upper) | (wanted < lower)
        if not over.any():
            return dq
        self.limited_periods += 1
        edge = np.where(wanted > upper, upper, lower)[over]  # where each joint must stop
        alpha = float(np.min((edge - qd_d[over]) / rate[over]))
        alpha = min(max(alpha, 0.0), 1.0)
        dq = np.minimum(np.maximum(q_d + self._dq_prev + alpha * (dq - self._dq_prev), low), high)
        dq = dq - q_d
        # what the limited offsets do to the plate (first order): its tilt and shift
        J = self.robot.jacobian(q_d) if J is None else J
        turn = R_ref[:, :2].T @ (J[3:] @ dq)  # about the plate's x and y
        moved = R_ref.T @ (J[:3] @ dq)  # the plate centre, plate frame
        h = self.pivot_height
        tilt = np.array([turn[1], -turn[0]])
        shift = moved[:2] - np.array([-h * turn[1], h * turn[0]])
        tilt_before, shift_before = before
        self.tilt.y, self.tilt.rate = tilt, (tilt - tilt_before) / dt
        if self.lqr is not None:
            self.shift.y, self.shift.rate = shift, (shift - shift_before) / dt
        return dq

    # ---- joint offsets --------------------------------------------------------------------------
    def _joint_offsets(
        self, q_d: Array, R_ref: Array, J_ref: Array, hold: tuple[Array, Array]
    ) -> Array:
        """The offsets (n_joints,) rad that tilt the plate (pose R_ref (3, 3), Jacobian J_ref
        (6, n_joints) at the plan's q_d) by this period's tilt about the pivot and shift it,
        within the bounds ``hold`` (`balancing_joints`; its first pass compiled, the general
        path taken where a joint is held or the conditions lose rank)."""
        tilt, shift, h = self.tilt.y, self.shift.y, self.pivot_height
        if not plate_kernels.HAVE_BLAS:
            twist = balancing_twist_reference(R_ref, tilt, shift, h)
            return balancing_joints(self.robot, q_d, R_ref, twist, hold, J_ref)
        workspace = _dgelsd_workspace(5, self.robot.n_joints, 1e-9)
        twist, dq, done = plate_kernels.joint_offsets(
            J_ref, R_ref, (tilt, shift, h), q_d, *hold, *workspace
        )
        return dq if done else balancing_joints(self.robot, q_d, R_ref, twist, hold, J_ref)

    def _joint_offsets_compiled(
        self, q_d: Array, qd_d: Array, R_ref: Array, J_ref: Array
    ) -> tuple[Array, tuple[Array, Array], bool]:
        """`_joint_offsets` within `range_bounds` of q_d, its first pass compiled with the
        bounds and the speed test of `_within_limits` (`plate_kernels.balancing_step`): the
        offsets (n_joints,), the bounds, and whether the test passed them (False: not known,
        `_within_limits` tests)."""
        lwork, liwork = _dgelsd_workspace(5, len(q_d), 1e-9)
        twist, dq, done, low, high, beyond = plate_kernels.balancing_step(
            J_ref, R_ref, self.tilt.y, self.shift.y, self.pivot_height, q_d, qd_d,
            self.robot.joint_limits, RANGE_MARGIN, lwork, liwork,
            self._dq_prev, self.dt, self._brake, self._speed_bound,
        )  # fmt: skip
        if not done:
            return (
                balancing_joints(self.robot, q_d, R_ref, twist, (low, high), J_ref),
                (low, high),
                False,
            )
        return dq, (low, high), not beyond

    # ---- the loop ------------------------------------------------------------------------------
    def _encoders(self, t: float, sensors: RobotSensors, q_d: Array) -> tuple[Array, ...]:
        """The plate's pose at the encoders' q and at the plan's q_d, with the encoders'
        twist and acceleration (`_plate_moves`): p_meas (3,), R_meas, R_ref (3, 3), J_ref
        (6, n_joints) (the general path of `offsets`; robot.fk and robot.jacobian)."""
        both = np.array([sensors.q, q_d])
        (p_meas, _), (R_meas, R_ref) = self.robot.fk(both)
        J_meas, J_ref = self.robot.jacobian(both)
        # the plate's twist from the encoders, its acceleration over the last period
        if plate_kernels.HAVE_BLAS:
            twist, self._accel = plate_kernels.encoder_twist(
                J_meas, sensors.qd, self._twist, self._twist_valid, self.dt
            )
        else:
            twist = J_meas @ sensors.qd
            self._accel = (twist - self._twist) / self.dt if self._twist_valid else np.zeros(6)
        self._plate_moves(t, p_meas, R_meas, twist)
        return p_meas, R_meas, R_ref, J_ref

    def _plate_moves(self, t: float, p_meas: Array, R_meas: Array, twist: Array) -> None:
        """Keep the plate's pose (3,), (3, 3) at t (s) (`on_measurement`) and twist (6,) from
        the encoders, a compliant mount's deflection added (`_accel` has the period's
        acceleration)."""
        if self.mount is not None:  # the plate moves with the flange plus the deflection
            normal = R_meas[:, 2]
            p_meas = p_meas + self.mount.deflection * normal
            self._accel[:3] += self.mount.acceleration * normal
        self._poses.append((t, p_meas, R_meas))
        self._twist, self._twist_valid = twist, True

    def offsets(
        self, t: float, sensors: RobotSensors, q_d: Array, qd_d: Array, qdd_d: Array
    ) -> tuple[Array, Array]:
        """The balanced reference (q, qd) (n_joints,), (n_joints,) for the planned one at time t
        (s)."""
        dt = self.dt
        if self._geometry is not None:  # (compiled in one call, the memo told of q's pose)
            encoders, previous = (sensors.q, sensors.qd), (self._twist, self._twist_valid)
            motion = plate_kernels.encoders_and_plan(
                self._geometry, *encoders, q_d, qd_d, *previous, self._plan_velocity,
                self.gravity, dt,
            )  # fmt: skip
            P, R, J, twist, self._accel, plan_velocity, f_ref, (tilt, tilt_rate) = motion
            self.robot.kinematics.remember_pose(sensors.q, P[0], R[0])
            p_meas, (R_meas, R_ref), J_ref = P[0], R, J[1]
            self._plate_moves(t, p_meas, R_meas, twist)
            normal_force = self._estimate(t, sensors, R_meas)
            self._plan_velocity = plan_velocity
        else:
            p_meas, R_meas, R_ref, J_ref = self._encoders(t, sensors, q_d)
            normal_force = self._estimate(t, sensors, R_meas)
            # the plan's own specific force (its plate acceleration differenced over the
            # period, without the balancing motion) in the plan's plate frame, and the
            # balancing tilt the plate has (encoders) relative to the plan's orientation,
            # with its rate
            motion = (J_ref, R_ref, R_meas, qd_d, self._plan_velocity, self._twist, self.gravity)
            if plate_kernels.HAVE_BLAS:
                plan = plate_kernels.plan_motion(*motion, dt)
            else:
                plan = plan_motion_reference(*motion, dt)
            self._plan_velocity, f_ref, (tilt, tilt_rate) = plan
        measured = (tilt, tilt_rate)
        # (tilt and shift get new arrays each period, never changed in place: no copies)
        before = (self.tilt.y, self.shift.y)
        estimate = (self.position, self.velocity)  # (the law leaves the estimate as it is)
        self._law(f_ref, measured, estimate)
        if plate_kernels.HAVE_BLAS:  # (bounds, offsets and the speed test in one call)
            dq, hold, within = self._joint_offsets_compiled(q_d, qd_d, R_ref, J_ref)
        else:
            hold = range_bounds(self.robot, q_d)  # the same for the hold and the braking bound
            dq, within = self._joint_offsets(q_d, R_ref, J_ref, hold), False
        if self.limits and not within:
            dq = self._within_limits(q_d, qd_d, R_ref, dq, before, hold, J_ref)
        phi, s = self.tilt.y, self.shift.y
        q_out = q_d + dq
        qd_out = qd_d + (dq - self._dq_prev) / dt
        self._dq_prev = dq
        position, velocity = estimate
        if position is not None:
            self.samples.append(
                BalanceSample(t, position, velocity, phi, s, normal_force, measured[0])
            )
        return q_out, qd_out
