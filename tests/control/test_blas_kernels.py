"""The balancing kernels that call numpy's BLAS and scipy's LAPACK directly
(`plate_kernels.matvec` and its kin, `dgelsd`, `balancing_twist`, `joint_offsets`,
`plate_frame`, `ft_contact`, `encoder_twist`, `plan_motion`, `ball_acceleration`) against the
numpy forms they replace, bit for bit on random inputs: the same library routines with the
same arguments, the same element-wise operations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.linalg import lapack

from ballcatch.config import ScenarioConfig
from ballcatch.control import plate_kernels
from ballcatch.control.balancing import ball_on_plate
from ballcatch.control.plate_balancer import (
    PlateBalancer,
    balancing_joints,
    balancing_twist_reference,
    least_squares,
    plan_motion_reference,
    range_bounds,
)
from ballcatch.control.plate_ball import PlateBallModel, rolling_factor
from ballcatch.robot import robot_from_config
from ballcatch.sensors import RobotSensors

pytestmark = pytest.mark.skipif(not plate_kernels.HAVE_BLAS, reason="numpy's OpenBLAS not found")


def _rotation(rng) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return np.ascontiguousarray(Q)


def test_the_products_are_numpys():
    rng = np.random.default_rng(0)
    for _ in range(2000):
        J = rng.normal(size=(2, 6, 6))[1]  # (a view, as the Jacobian's pair gives it)
        R, v, w = rng.normal(size=(3, 3)), rng.normal(size=6), rng.normal(size=3)
        y6, y3, y2, Y = np.empty(6), np.empty(3), np.empty(2), np.empty((2, 6))
        plate_kernels.matvec(J, v, y6)
        np.testing.assert_array_equal(y6, J @ v)
        plate_kernels.matvec(R, w, y3)
        np.testing.assert_array_equal(y3, R @ w)
        plate_kernels.matvec_t(R, w, y3)
        np.testing.assert_array_equal(y3, R.T @ w)
        plate_kernels.matvec_t(R[:, :2], v[3:], y2)
        np.testing.assert_array_equal(y2, R[:, :2].T @ v[3:])
        plate_kernels.matmul_tn(R[:, :2], J[3:], Y)
        np.testing.assert_array_equal(Y, R[:, :2].T @ J[3:])


@pytest.mark.parametrize("shape", [(5, 6), (5, 4), (3, 3)])
def test_dgelsd_is_scipys(shape):
    rng = np.random.default_rng(1)
    m, n = shape
    work, iwork, _ = lapack.dgelsd_lwork(m, n, 1, 1e-9)
    for k in range(500):
        A, b = rng.normal(size=shape), rng.normal(size=m)
        if k % 5 == 0:  # rank deficient
            A[:, 0] = A[:, 1]
        x, rank, info = plate_kernels.dgelsd(A, b, 1e-9, int(work), int(iwork))
        want, want_rank = least_squares(A, b, 1e-9)
        np.testing.assert_array_equal(x, want)
        assert (rank, info) == (want_rank, 0)


def test_the_balancing_twist_and_joint_offsets_are_the_numpy_forms():
    robot = robot_from_config(ScenarioConfig().robot)
    rng = np.random.default_rng(2)
    work, iwork, _ = lapack.dgelsd_lwork(5, 6, 1, 1e-9)
    stood = 0
    for k in range(500):
        low, high = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
        q = rng.uniform(low + 0.02, high - 0.02)
        if k % 4 == 0:  # a joint near its stop: held
            q[4] = high[4] - rng.uniform(0.0, 0.012)
        J = robot.jacobian(np.array([q, q]))[1]
        R = _rotation(rng)
        tilt, shift = rng.normal(0.0, 0.02, 2), rng.normal(0.0, 0.01, 2)
        if k % 7 == 0:
            tilt[1] = -0.0  # signed zeros pass through
        twist = plate_kernels.balancing_twist(R, tilt, shift, 0.2)
        want = balancing_twist_reference(R, tilt, shift, 0.2)
        np.testing.assert_array_equal(twist, want)
        assert np.array_equal(np.signbit(twist), np.signbit(want))
        hold = range_bounds(robot, q)
        balancing = (tilt, shift, 0.2)
        got_twist, dq, done = plate_kernels.joint_offsets(
            J, R, balancing, q, *hold, int(work), int(iwork)
        )
        np.testing.assert_array_equal(got_twist, want)
        if done:
            stood += 1
            np.testing.assert_array_equal(dq, balancing_joints(robot, q, R, twist, hold, J))
    assert 100 < stood < 500  # both paths seen


def test_the_ft_contact_is_ball_on_plate():
    robot = robot_from_config(ScenarioConfig().robot)
    h = float(robot.plate_surface[2])
    rng = np.random.default_rng(3)
    for k in range(1000):
        R = _rotation(rng)
        gravity = np.array([0.0, 0.0, -9.81])
        accel, twist = rng.normal(0.0, 5.0, 6), rng.normal(0.0, 2.0, 6)
        frame = plate_kernels.plate_frame(R, gravity, accel, twist)
        want = [R.T @ v for v in (gravity, accel[:3], accel[3:], twist[3:])]
        np.testing.assert_array_equal(frame, want)
        force = rng.normal(0.0, 5.0, 3) + np.array([0.0, 0.0, 0.0 if k % 3 else -20.0])
        torque = rng.normal(0.0, 0.5, 3)
        inertia = robot.plate_inertia if k % 2 else rng.normal(0.0, 0.01, (3, 3))
        x, y, pressing = plate_kernels.ft_contact(
            frame, force, torque, robot.plate_mass, robot.plate_com, inertia, h
        )
        robot_k = robot if k % 2 else _with_inertia(robot, inertia)
        g, a, alpha, w = want
        reading = ball_on_plate(robot_k, force, torque, g, a, w, alpha)
        np.testing.assert_array_equal([x, y], reading.position)
        assert pressing == reading.normal_force


def _with_inertia(robot, inertia):
    return dataclasses.replace(robot, plate_inertia=inertia)


def test_the_encoder_twist_and_plan_motion_are_the_numpy_forms():
    robot = robot_from_config(ScenarioConfig().robot)
    rng = np.random.default_rng(4)
    gravity = np.array([0.0, 0.0, -9.81])
    for k in range(500):
        low, high = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
        both = rng.uniform(low, high, (2, 6))
        J = robot.jacobian(both)
        _, R = robot.fk(both)
        qd, qd_d = rng.normal(0.0, 1.0, 6), rng.normal(0.0, 1.0, 6)
        previous, dt = rng.normal(0.0, 1.0, 6), 0.001
        twist, accel = plate_kernels.encoder_twist(J[0], qd, previous, k % 5 != 0, dt)
        np.testing.assert_array_equal(twist, J[0] @ qd)
        want_accel = (J[0] @ qd - previous) / dt if k % 5 else np.zeros(6)
        np.testing.assert_array_equal(accel, want_accel)
        plan_velocity = rng.normal(0.0, 1.0, 3)
        args = (J[1], R[1], R[0], qd_d, plan_velocity, twist, gravity, dt)
        for got, want in zip(
            plate_kernels.plan_motion(*args), plan_motion_reference(*args), strict=True
        ):
            np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("rolling_friction", [0.0, 0.002])
def test_the_ball_acceleration_is_the_models(rolling_friction):
    model = PlateBallModel(0.12, rolling_factor(True), rolling_friction)
    rng = np.random.default_rng(5)
    for k in range(1000):
        state = rng.normal(0.0, 0.05, (2, 3))
        if k % 4 == 0:
            state[:, 1] = 0.0  # at rest (no rolling friction's direction)
        frame = rng.normal(0.0, 3.0, (4, 3)) + np.array([0.0, 0.0, -9.81])
        g, a, alpha, w = frame
        got = plate_kernels.ball_acceleration(
            model.rolling, model.radius, model.rolling_friction, state, frame
        )
        want = model.acceleration(state[:, 0], state[:, 1], g - a, w, alpha)
        np.testing.assert_array_equal(got, want)


def test_strided_vectors_are_read_as_numpy_reads_them_and_strided_rows_refused():
    rng = np.random.default_rng(6)
    J, x = rng.normal(size=(6, 6)), rng.normal(size=12)[::2]
    y = np.empty(12)[::2]
    plate_kernels.matvec(J, x, y)
    np.testing.assert_array_equal(y, J @ x)
    plate_kernels.matvec_t(J, x, y)
    np.testing.assert_array_equal(y, J.T @ x)
    with pytest.raises(ValueError):
        plate_kernels.matvec(rng.normal(size=(6, 12))[:, ::2], x, y)


SWAY = np.array([1.0, -0.5, 0.3, 0.2, 0.4, 0.1])  # rad, per joint


def _drive(robot, periods: int) -> list[np.ndarray]:
    """The balanced references of a PlateBalancer over ``periods`` control periods of a plan
    swaying about a level plate pose, with a ball pressing a little off centre (F/T) and
    the encoders a little off the plan."""
    balancer = PlateBalancer(ScenarioConfig(), robot)
    rng = np.random.default_rng(8)
    q0 = robot.ik(np.array([0.5, 0.25, 0.83]), np.eye(3))[0]
    outputs = []
    for k in range(periods):
        t = 1.0 + 0.001 * k
        w = 2.0 * np.pi * 0.7
        q_d = q0 + 0.02 * np.sin(w * t) * SWAY
        qd_d = 0.02 * w * np.cos(w * t) * SWAY
        force = np.array([0.1, -0.05, robot.plate_mass * 9.81 + 6.0]) + rng.normal(0, 0.02, 3)
        torque = np.array([0.12, -0.3, 0.0]) + rng.normal(0, 0.002, 3)
        q = q_d + rng.normal(0.0, 1e-4, 6)
        sensors = RobotSensors(t, q, qd_d + rng.normal(0.0, 1e-3, 6), force, torque)
        outputs.extend(balancer.offsets(t, sensors, q_d, qd_d, np.zeros(6)))
    assert balancer.position is not None  # the filter ran
    return outputs


def test_the_balancer_is_the_same_without_the_blas_kernels(monkeypatch):
    robot = robot_from_config(ScenarioConfig().robot)
    compiled = _drive(robot, 300)
    monkeypatch.setattr(plate_kernels, "HAVE_BLAS", False)
    for got, want in zip(_drive(robot, 300), compiled, strict=True):
        np.testing.assert_array_equal(got, want)


def test_the_fused_poses_and_jacobians_are_robot_fk_and_jacobian():
    robot = robot_from_config(ScenarioConfig().robot)
    kin = robot.kinematics
    rng = np.random.default_rng(11)
    for _ in range(50):
        q, q_d = rng.uniform(-2.0, 2.0, 6), rng.uniform(-2.0, 2.0, 6)
        P, R, J = plate_kernels.poses_and_jacobians(kin.geometry.vector, q, q_d)
        both = np.array([q, q_d])
        P_want, R_want = robot.fk(both)
        np.testing.assert_array_equal(P, P_want)
        np.testing.assert_array_equal(R, R_want)
        np.testing.assert_array_equal(J, robot.jacobian(both))
        kin.remember_pose(q, P[0], R[0])  # the memo's answer is fk's, a copy
        p_memo, R_memo = robot.fk(q)
        np.testing.assert_array_equal(p_memo, P[0])
        np.testing.assert_array_equal(R_memo, R[0])
        assert p_memo is not P[0] and not np.shares_memory(p_memo, P)


@pytest.mark.parametrize("brake", [np.inf, 40.0])
def test_the_fused_lqr_law_is_its_steps(brake):
    from ballcatch.control.lqr_balancing import LQRBalancer
    from ballcatch.control.plate_balancer import _SecondOrder

    lqr = LQRBalancer(PlateBallModel(0.12, rolling_factor(True)), 9.81, 60.0, 3.0)
    gains = (lqr.K_centre, lqr.K_rim, lqr.rim_from, lqr.rim_full, 60.0, 3.0)
    rng = np.random.default_rng(12)
    for _ in range(300):
        estimate = tuple(rng.normal(0.0, 0.05, (2, 2)) * rng.choice([0.2, 1.0, 3.0]))
        measured = tuple(rng.normal(0.0, 0.02, (2, 2)))
        f_ref = np.array([*rng.normal(0.0, 0.5, 2), -9.81 + rng.normal(0.0, 1.0)])
        tilt, shift = _SecondOrder(2.0), _SecondOrder(1.0)
        tilt.y, tilt.rate = rng.normal(0.0, 0.05, 2), rng.normal(0.0, 1.0, 2)
        shift.y, shift.rate = rng.normal(0.0, 0.01, 2), rng.normal(0.0, 0.1, 2)
        law = plate_kernels.lqr_law(
            estimate, measured, f_ref, (tilt.y, tilt.rate), (shift.y, shift.rate), gains,
            0.001, (0.06, brake, 0.02, brake),
        )  # fmt: skip
        state = plate_kernels.lqr_state(*estimate, *measured, shift.y, shift.rate, f_ref)
        tilt_accel, shift_accel = lqr.command(state)
        tilt.accelerate(tilt_accel, 0.001, 0.06, brake)
        shift.accelerate(shift_accel, 0.001, 0.02, brake)
        for got, want in zip(law, (tilt.y, tilt.rate, shift.y, shift.rate), strict=True):
            np.testing.assert_array_equal(got, want)


def test_the_fused_encoders_and_plan_are_the_separate_kernels():
    robot = robot_from_config(ScenarioConfig().robot)
    g, gravity = robot.kinematics.geometry.vector, np.array([0.0, 0.0, -9.81])
    rng = np.random.default_rng(13)
    for k in range(50):
        q, qd, q_d, qd_d, previous = rng.uniform(-2.0, 2.0, (5, 6))
        plan_velocity, valid = rng.normal(size=3), bool(k % 2)
        got = plate_kernels.encoders_and_plan(
            g, q, qd, q_d, qd_d, previous, valid, plan_velocity, gravity, 0.001
        )
        P, R, J = plate_kernels.poses_and_jacobians(g, q, q_d)
        twist, accel = plate_kernels.encoder_twist(J[0], qd, previous, valid, 0.001)
        plan = plate_kernels.plan_motion(
            J[1], R[1], R[0], qd_d, plan_velocity, twist, gravity, 0.001
        )
        for a, b in zip(got, (P, R, J, twist, accel, *plan), strict=True):
            np.testing.assert_array_equal(a, b)


def test_the_fused_ft_reading_and_filter_input_are_the_separate_kernels():
    robot = robot_from_config(ScenarioConfig().robot)
    model = PlateBallModel(0.12, rolling_factor(True), rolling_friction=0.002)
    rng = np.random.default_rng(14)
    for _ in range(50):
        R, (gravity, force, torque, com), accel, twist = (
            _rotation(rng),
            rng.normal(size=(4, 3)),
            rng.normal(size=6),
            rng.normal(size=6),
        )
        inertia = robot.plate_inertia
        got = plate_kernels.ft_reading(R, gravity, accel, twist, force, torque, 0.8, com,
                                       inertia, 0.01)  # fmt: skip
        frame = plate_kernels.plate_frame(R, gravity, accel, twist)
        np.testing.assert_array_equal(got[0], frame)
        assert got[1:] == plate_kernels.ft_contact(frame, force, torque, 0.8, com, inertia, 0.01)
        state = rng.normal(size=(2, 3)) * 0.05
        params = (model.rolling, model.radius, model.rolling_friction)
        a_x, a_y = plate_kernels.ball_acceleration(*params, state, frame)
        std = plate_kernels.ft_std(frame, 0.003, 1e-4)
        assert plate_kernels.filter_input(params, state, frame, 0.003, 1e-4) == (a_x, a_y, std)


def test_the_fused_balancing_step_is_the_separate_kernels():
    robot = robot_from_config(ScenarioConfig().robot)
    g, limits = robot.kinematics.geometry.vector, robot.joint_limits
    lwork, liwork, _ = lapack.dgelsd_lwork(5, 6, 1, 1e-9)
    rng = np.random.default_rng(15)
    brake, speed_bound = np.full(6, 40.0), 0.5 * robot.velocity_limits
    for k in range(100):
        q_d = rng.uniform(limits[:, 0], limits[:, 1])
        if k % 4 == 0:  # a joint at its range's end: held
            q_d[4] = limits[4, 1] - 0.001
        qd_d, dq_prev = rng.normal(0.0, 0.5, 6), rng.normal(0.0, 1e-3, 6)
        _, R, J = plate_kernels.poses_and_jacobians(g, q_d, q_d)
        tilt, shift = rng.normal(0.0, 0.02, 2), rng.normal(0.0, 0.005, 2)
        got = plate_kernels.balancing_step(
            J[0], R[0], tilt, shift, 0.05, q_d, qd_d, limits, 0.01, int(lwork), int(liwork),
            dq_prev, 0.001, brake, speed_bound,
        )  # fmt: skip
        low, high = plate_kernels.range_bounds(limits, 0.01, q_d)
        twist, dq, done = plate_kernels.joint_offsets(
            J[0], R[0], (tilt, shift, 0.05), q_d, low, high, int(lwork), int(liwork)
        )
        beyond = done and plate_kernels.beyond_limits(
            dq, dq_prev, 0.001, q_d, qd_d, low, high, brake, speed_bound
        )
        for a, b in zip(got, (twist, dq, done, low, high, beyond), strict=True):
            np.testing.assert_array_equal(a, b)
