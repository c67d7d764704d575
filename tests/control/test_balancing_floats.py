"""The balancing loop's plain-float arithmetic (`plate_balancer`, `balancing`, `lqr_balancing`)
and the joint speed test's kernel against the numpy forms they replaced, bit for bit on random
inputs: the same operations in the same order, only without numpy's per-call cost."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.config import ScenarioConfig
from ballcatch.control import plate_kernels
from ballcatch.control.balancing import ball_wrench, contact_point
from ballcatch.control.lqr_balancing import LQRBalancer
from ballcatch.control.plate_balancer import (
    _SecondOrder,
    ft_std_reference,
    least_squares,
    lqr_state_reference,
    range_bounds,
    range_bounds_reference,
)
from ballcatch.control.plate_ball import PlateBallModel, rolling_factor
from ballcatch.robot import robot_from_config


def _accelerate_in_numpy(y, rate, accel, dt, bound, brake):
    """`_SecondOrder.accelerate` as vectors: the new (y, rate)."""
    rate = rate + dt * accel
    norm = float(np.linalg.norm(y))
    if np.isfinite(brake) and norm > 0.0:
        outward = y / norm
        speed = float(rate @ outward)
        allowed = float(np.sqrt(2.0 * brake * max(bound - norm, 0.0)))
        if speed > allowed:
            rate = rate - (speed - allowed) * outward
    y = y + dt * rate
    norm = float(np.linalg.norm(y))
    if norm > bound:
        outward = y / norm
        y = bound * outward
        rate = rate - max(float(rate @ outward), 0.0) * outward
    return y, rate


@pytest.mark.parametrize("brake", [np.inf, 40.0])
def test_the_second_order_accelerates_as_its_vector_form(brake):
    rng = np.random.default_rng(0)
    for _ in range(500):
        s = _SecondOrder(2.0)
        s.y, s.rate = rng.normal(0.0, 0.05, 2), rng.normal(0.0, 1.0, 2)
        accel = rng.normal(0.0, 200.0, 2)
        expected = _accelerate_in_numpy(s.y, s.rate, accel, 0.001, 0.06, brake)
        s.accelerate(accel, 0.001, 0.06, brake)
        np.testing.assert_array_equal(s.y, expected[0])
        np.testing.assert_array_equal(s.rate, expected[1])


def test_the_lqr_command_is_its_vector_form():
    lqr = LQRBalancer(PlateBallModel(0.12, rolling_factor(True)), 9.81, 60.0, 3.0)
    rng = np.random.default_rng(1)
    for _ in range(300):
        state = rng.normal(0.0, 0.05, (2, 6)) * rng.choice([0.2, 1.0, 3.0])
        r = float(np.linalg.norm(state[:, 0]))
        share = float(np.clip((r - lqr.rim_from) / (lqr.rim_full - lqr.rim_from), 0.0, 1.0))
        K = (1.0 - share) * lqr.K_centre + share * lqr.K_rim
        u = -state @ K.T
        expected = []
        for column, bound in ((0, lqr.max_tilt_accel), (1, lqr.max_shift_accel)):
            norm = float(np.linalg.norm(u[:, column]))
            expected.append(u[:, column] * (bound / norm) if norm > bound else u[:, column])
        assert lqr.rim_share(state[:, 0]) == share
        for got, want in zip(lqr.command(state), expected, strict=True):
            np.testing.assert_array_equal(got, want)


def test_the_ball_wrench_and_contact_point_are_their_vector_form():
    robot = robot_from_config(ScenarioConfig().robot)
    m_p, c, inertia = robot.plate_mass, robot.plate_com, robot.plate_inertia
    h = float(robot.plate_surface[2])
    rng = np.random.default_rng(2)
    for _ in range(300):
        force, torque = rng.normal(0.0, 5.0, 3), rng.normal(0.0, 0.5, 3)
        g = rng.normal(0.0, 1.0, 3) + np.array([0.0, 0.0, -9.81])
        a = rng.normal(0.0, 3.0, 3)
        w, alpha = rng.normal(0.0, 2.0, 3), rng.normal(0.0, 50.0, 3)
        specific = g - a
        F_b = -m_p * specific - force
        M_b = -torque - m_p * np.cross(c, specific)
        M_b = M_b + inertia @ alpha + np.cross(w, inertia @ w)
        got_F, got_M = ball_wrench(robot, force, torque, g, a, w, alpha)
        np.testing.assert_array_equal(got_F, F_b)
        np.testing.assert_array_equal(got_M, M_b)
        reading = contact_point(F_b, M_b, h)
        if -F_b[2] > 1e-9:
            x = (h * F_b[0] - M_b[1]) / F_b[2]
            y = (M_b[0] + h * F_b[1]) / F_b[2]
            np.testing.assert_array_equal(reading.position, [x, y])
        assert reading.normal_force == -float(F_b[2])


def test_the_speed_test_kernel_is_the_numpy_test():
    robot = robot_from_config(ScenarioConfig().robot)
    brake, speed_bound = np.full(6, 30.0), 0.5 * robot.velocity_limits
    rng = np.random.default_rng(3)
    outcomes = set()
    for k in range(2000):
        low, high = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
        q_d = rng.uniform(low, high)
        if k % 4 == 0:  # at or past a hold bound
            q_d = np.where(rng.random(6) < 0.5, low + rng.uniform(0.0, 0.02, 6), q_d)
        qd_d = rng.normal(0.0, 1.0, 6) * (k % 3 != 0)  # (zero speeds too: a plan at rest)
        dq_prev, dq = rng.normal(0.0, 1e-3, 6), rng.normal(0.0, 1e-3, 6)
        hold_low, hold_high = range_bounds(robot, q_d)
        rate = (dq - dq_prev) / 0.001
        wanted = qd_d + rate
        q_ref = q_d + dq_prev
        up = np.sqrt(2.0 * brake * np.maximum(hold_high - q_ref, 0.0))
        down = np.sqrt(2.0 * brake * np.maximum(q_ref - hold_low, 0.0))
        upper = np.maximum(np.minimum(speed_bound, up), qd_d)
        lower = np.minimum(np.maximum(-speed_bound, -down), qd_d)
        over = bool(((wanted > upper) | (wanted < lower)).any())
        args = (dq, dq_prev, 0.001, q_d, qd_d, hold_low, hold_high, brake, speed_bound)
        assert plate_kernels.beyond_limits(*args) == over
        outcomes.add(over)
    assert outcomes == {True, False}


def test_the_range_bounds_kernel_is_the_numpy_form():
    robot = robot_from_config(ScenarioConfig().robot)
    low, high = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    rng = np.random.default_rng(5)
    for _ in range(1000):
        q = rng.uniform(low - 0.02, high + 0.02)  # inside, within the margin, and past the ends
        for got, want in zip(range_bounds(robot, q), range_bounds_reference(robot, q), strict=True):
            np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("shape", [(5, 6), (5, 5), (5, 4), (5, 2)])
def test_least_squares_is_numpys_lstsq(shape):
    """The same LAPACK routine as np.linalg.lstsq (dgelsd): solution and rank, full rank or
    not (the wrist's joint 5 held leaves four columns for five conditions)."""
    rng = np.random.default_rng(6)
    for k in range(500):
        A = rng.normal(size=shape) * rng.uniform(0.01, 1.0, shape[1])
        if k % 5 == 0:  # a rank-deficient system
            A[:, -1] = A[:, 0]
        b = rng.normal(size=shape[0])
        x, rank = least_squares(A, b, 1e-9)
        expected, _, expected_rank, _ = np.linalg.lstsq(A, b, rcond=1e-9)
        assert rank == expected_rank
        np.testing.assert_allclose(x, expected, rtol=1e-12, atol=1e-14)


def test_the_lqr_state_kernel_is_its_float_form():
    rng = np.random.default_rng(6)
    for k in range(500):
        rows = [rng.normal(0.0, 0.05, 2) for _ in range(6)]
        if k % 5 == 0:
            rows[2][0] = -0.0  # signed zeros pass through
        f_ref = rng.normal(0.0, 1.0, 3) + np.array([0.0, 0.0, -9.81])
        got = plate_kernels.lqr_state(*rows, f_ref)
        want = lqr_state_reference(*rows, f_ref)
        np.testing.assert_array_equal(got, want)
        assert np.array_equal(np.signbit(got), np.signbit(want))


def test_the_ft_std_kernel_is_its_float_form():
    rng = np.random.default_rng(7)
    for k in range(2000):
        frame = rng.normal(0.0, 10.0 ** rng.uniform(-3, 3), (4, 3))
        if k % 10 == 0:
            frame[2] = 0.0
        got = plate_kernels.ft_std(frame, 0.003, 1e-4 * (k % 3))
        assert got == ft_std_reference(frame[2], 0.003, 1e-4 * (k % 3))
