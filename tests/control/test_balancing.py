"""The F/T estimate of the ball's position on the plate and the balancing law (pure math)."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.control.balancing import (
    BalancingController,
    BalancingGains,
    BallOnPlate,
    ball_on_plate,
)
from ballcatch.control.plate_balancer import balancing_joints


def _reading(robot, contact_xy, F_ball, g, a, omega, alpha):
    """What the sensor reads (force, torque on the plate by the flange, sensor frame) for a
    ball pressing with F_ball at the surface point contact_xy: Newton-Euler for the plate."""
    m, c, h, inertia = (
        robot.plate_mass,
        robot.plate_com,
        robot.plate_surface[2],
        robot.plate_inertia,
    )
    r = np.array([*contact_xy, h])
    force = m * (a - g) - F_ball
    torque = -np.cross(r, F_ball) - m * np.cross(c, g - a) + inertia @ alpha
    torque += np.cross(omega, inertia @ omega)
    return force, torque


def test_the_contact_point_is_recovered_from_the_wrench(robot, rng):
    for _ in range(100):
        xy = rng.uniform(-0.15, 0.15, 2)
        F_ball = np.array([*rng.normal(0, 3, 2), -rng.uniform(2, 40)])  # pressing: -z
        g, a = rng.normal(0, 5, 3), rng.normal(0, 10, 3)
        omega, alpha = rng.normal(0, 2, 3), rng.normal(0, 50, 3)
        force, torque = _reading(robot, xy, F_ball, g, a, omega, alpha)
        estimate = ball_on_plate(robot, force, torque, g, a, omega, alpha)
        np.testing.assert_allclose(estimate.position, xy, atol=1e-12)
        assert estimate.normal_force == pytest.approx(-F_ball[2])


def test_without_the_plates_rotation_its_inertia_reads_as_a_ball_off_centre(robot):
    g, zero = np.array([0.0, 0.0, -9.81]), np.zeros(3)
    alpha = np.array([50.0, 0.0, 0.0])  # a brisk tilt
    force, torque = _reading(robot, (0.0, 0.0), np.array([0, 0, -6.0]), g, zero, zero, alpha)
    ignored = ball_on_plate(robot, force, torque, g, zero)
    assert np.linalg.norm(ignored.position) > 0.05  # 7 cm of error for a centred ball
    taken = ball_on_plate(robot, force, torque, g, zero, zero, alpha)
    np.testing.assert_allclose(taken.position, 0.0, atol=1e-12)


def test_the_law_tilts_the_plate_so_that_the_ball_rolls_back_to_the_centre():
    gains = BalancingGains(kp=5.0, kd=3.0, max_tilt=0.25, rolling=0.6)
    law = BalancingController(gains, filter_hz=10.0, contact_force=2.0)
    assert not law.observe(0.0, BallOnPlate(np.array([0.05, 0.0]), 0.5))  # not pressing
    assert law.position is None and np.all(law.tilt(np.array([0, 0, -9.81])) == 0.0)
    assert law.observe(0.0, BallOnPlate(np.array([0.05, -0.02]), 6.0))
    delta = law.tilt(np.array([0.0, 0.0, -9.81]))  # level plate, at rest
    # a rotation delta (about the plate's x, y axes) changes the specific force along the plate
    # by f_n (delta_y, -delta_x): it must point back to the centre, as much as the law wants
    f_t = 9.81 * np.array([delta[1], -delta[0]])
    np.testing.assert_allclose(0.6 * f_t, -5.0 * np.array([0.05, -0.02]), rtol=1e-9)
    far = BalancingController(gains, 10.0, 2.0)
    far.observe(0.0, BallOnPlate(np.array([0.5, 0.0]), 6.0))
    assert np.linalg.norm(far.tilt(np.array([0.0, 0.0, -9.81]))) == pytest.approx(0.25)


def test_a_tilt_turns_the_plate_about_its_centre(robot):
    q = robot.ik(np.array([0.5, 0.0, 0.9]), np.eye(3))[0]
    p, R = robot.fk(q)
    twist = np.concatenate([np.zeros(3), R @ np.array([0.0, 1e-4, 0.0])])
    dq = balancing_joints(robot, q, R, twist)
    p2, R2 = robot.fk(q + dq)
    np.testing.assert_allclose(p2, p, atol=1e-8)
    np.testing.assert_allclose(R.T @ R2[:, 2], [1e-4, 0.0, 1.0], atol=1e-7)


def test_a_joint_at_its_stop_is_held_and_the_others_tilt_the_plate(robot):
    """Joint 5 a hundredth of a radian from its upper stop: the tilt that would push it past
    the stop is made by the other five joints (the turn about the normal left free)."""
    q = robot.ik(np.array([0.5, 0.0, 0.9]), np.eye(3))[0]
    high = robot.joint_limits[4, 1]
    for sign in (1.0, -1.0):
        twist = np.concatenate([np.zeros(3), np.array([0.0, sign * 1e-3, 0.0])])
        free = np.linalg.solve(robot.jacobian(q), twist)
        if free[4] > 0:
            break
    q = q.copy()
    q[4] = high - 0.005
    p, R = robot.fk(q)
    twist = np.concatenate([np.zeros(3), R @ np.array([0.0, 0.02, 0.0])])
    dq = balancing_joints(robot, q, R, twist)
    assert q[4] + dq[4] <= high
    p2, R2 = robot.fk(q + dq)
    np.testing.assert_allclose(p2, p, atol=2e-4)  # small-motion linearisation
    tilt = np.cross(R[:, 2], R2[:, 2])
    np.testing.assert_allclose(R.T @ tilt, [0.0, 0.02, 0.0], atol=1e-3)


def test_a_wrist_at_its_stop_does_not_freeze_the_balancing(robot):
    """The default toss's plan once ended with joint 5 0.04 deg from its stop, inside the
    0.01 rad hold margin, and the balancing had taken it a little below the plan: the braking
    bound then measured its room to the margin (none) while the hold let it go back up to the
    plan, and the step scaled down for it held every joint still while the ball rolled off.
    Now both bounds are the same (`range_bounds`): a tilt that shrinks (joint 5 back up towards
    the plan) or grows is made as the law asks, unscaled, joint 5 no further than the plan's
    angle; where joint 5 is held, the tilt stays exact and the plate centre moves a little
    with it (four joints for five conditions)."""
    from ballcatch.config import ScenarioConfig
    from ballcatch.control.plate_balancer import PlateBalancer

    balancer = PlateBalancer(ScenarioConfig(), robot)
    assert balancer.limits  # the default: speed, braking and range bounds
    q = robot.ik(np.array([0.5, 0.25, 0.83]), np.eye(3))[0].copy()
    high = robot.joint_limits[4, 1]
    q[4] = high - np.radians(0.04)
    _, R = robot.fk(q)
    J = robot.jacobian(q)
    zero = np.zeros(6)
    below = 0
    for axis in ([1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]):
        axis = np.array(axis)
        # the offsets so far: a 0.01 rad tilt (joint 5 taken below the plan, or held at it)
        before = np.concatenate([zero[:3], R @ (0.01 * axis)])
        for scale in (0.0101, 0.0099):  # this period: 1e-4 rad further, or back
            balancer._dq_prev = balancing_joints(robot, q, R, before)
            below += scale == 0.0101 and balancer._dq_prev[4] < -1e-6
            assert balancer._dq_prev[4] <= 1e-12
            twist = np.concatenate([zero[:3], R @ (scale * axis)])
            dq = balancing_joints(robot, q, R, twist)
            out = balancer._within_limits(q, zero, R, dq, (zero[:2], zero[:2]))
            assert q[4] + out[4] <= q[4] + 1e-12  # never past the plan, past the margin
            step = J @ (out - balancer._dq_prev)
            tilt = R[:, :2].T @ step[3:]  # about the plate's x and y (its normal turn is free)
            np.testing.assert_allclose(tilt, (scale - 0.01) * axis[:2], atol=1e-9)
            assert np.linalg.norm(step[:3]) < 0.5 * 1e-4  # under 0.5 mm per mrad of tilt
    assert balancer.limited_periods == 0  # nothing scaled: the bounds agree
    assert below == 2  # two of the tilts take joint 5 below the plan (the case that froze)


def test_a_balancing_step_faster_than_the_speed_bound_is_scaled_down(robot):
    """An offset step that would make a joint of the balanced reference faster than
    ``balance_speed_fraction`` of its limit is scaled down, all joints alike (the plate still
    moves the way the law asked, less far), and counted in ``limited_periods``."""
    from ballcatch.config import ScenarioConfig
    from ballcatch.control.plate_balancer import PlateBalancer

    cfg = ScenarioConfig()
    balancer = PlateBalancer(cfg, robot)
    q = robot.ik(np.array([0.5, 0.1, 0.9]), np.eye(3))[0]
    _, R = robot.fk(q)
    plan_qd = np.zeros(6)
    twist = np.concatenate([np.zeros(3), R @ np.array([0.02, 0.01, 0.0])])  # in one period
    dq = balancing_joints(robot, q, R, twist)
    limits = cfg.catching.balance_speed_fraction * robot.velocity_limits
    assert np.any(np.abs(dq) / balancer.dt > limits)  # asks too much
    out = balancer._within_limits(q, plan_qd, R, dq, (np.zeros(2), np.zeros(2)))
    assert balancer.limited_periods == 1
    assert np.all(np.abs(out) / balancer.dt <= limits + 1e-9)
    scale = out[np.abs(dq) > 1e-9] / dq[np.abs(dq) > 1e-9]
    np.testing.assert_allclose(scale, scale[0], rtol=1e-9)  # all joints alike
    assert 0.0 < scale[0] < 1.0
