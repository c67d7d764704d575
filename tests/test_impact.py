"""The moving-plate impact law (`ballcatch.impact`): the contact family from the direct catch
(u = v) to the indirect one (u = 0), its inverse, the two-body correction and the finite
contact."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.impact import (
    effective_mass,
    exit_plate_speed,
    plate_for_exit,
    plate_velocity_after,
    rebound_velocity,
    separation,
)

C = 0.8


def test_the_family_from_indirect_to_direct_catch(rng):
    for _ in range(100):
        v = rng.normal(size=3) * 4
        n = -v / np.linalg.norm(v)  # head on
        # u = 0: the ball comes back at c_r v (the still plate)
        np.testing.assert_allclose(rebound_velocity(v, np.zeros(3), n, C), -C * v, atol=1e-12)
        # u = v: nothing happens (the direct catch)
        np.testing.assert_allclose(rebound_velocity(v, v, n, C), v, atol=1e-12)
        # u = c_r v / (1 + c_r): the ball stops dead, at 0.44 of its speed
        u = C * v / (1 + C)
        np.testing.assert_allclose(rebound_velocity(v, u, n, C), 0.0, atol=1e-12)
        assert np.linalg.norm(u) == pytest.approx(C / (1 + C) * np.linalg.norm(v))  # 0.44 |v|
        # in between: (1 + c_r) u - c_r v along the normal
        s = rng.uniform(0, 1)
        np.testing.assert_allclose(rebound_velocity(v, s * v, n, C), (1 + C) * s * v - C * v,
                                   atol=1e-12)  # fmt: skip


def test_the_relative_normal_speed_is_reversed_and_the_tangential_kept(rng):
    for _ in range(100):
        v, u = rng.normal(size=3) * 3, rng.normal(size=3)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        out = rebound_velocity(v, u, n, C)
        before, after = (v - u) @ n, (out - u) @ n
        if before < 0:
            assert after == pytest.approx(-C * before)
        else:  # separating already: no impact
            np.testing.assert_allclose(out, v)
        tangential = (v - u) - ((v - u) @ n) * n
        np.testing.assert_allclose((out - u) - ((out - u) @ n) * n, tangential, atol=1e-12)


def test_plate_for_exit_inverts_the_law_also_with_a_finite_plate_mass(rng):
    for _ in range(100):
        v = np.array([0.0, -3.0, -3.5]) + rng.normal(size=3) * 0.5
        exit_velocity = np.array([0.0, 0.0, 1.5]) + rng.normal(size=3) * 0.3
        for mu in (0.0, 0.05):
            u, n = plate_for_exit(v, exit_velocity, C, mu)
            assert np.linalg.norm(n) == pytest.approx(1.0)
            np.testing.assert_allclose(np.cross(v - u, n), 0.0, atol=1e-12)  # no slip
            np.testing.assert_allclose(rebound_velocity(v, u, n, C, mu), exit_velocity,
                                       atol=1e-12)  # fmt: skip
            # momentum: m_ball (exit - v) + M_plate (u_after - u) = 0, mu = m_ball / M_plate
            du = plate_velocity_after(v, u, n, C, mu) - u
            np.testing.assert_allclose(du, -mu * (exit_velocity - v), atol=1e-12)
        speed = exit_plate_speed(v, exit_velocity, C)
        assert speed == pytest.approx(np.linalg.norm(plate_for_exit(v, exit_velocity, C)[0]))
    with pytest.raises(ValueError, match="direct catch"):
        plate_for_exit(v, v, C)


def test_vectorised_over_leading_dimensions(rng):
    V = rng.normal(size=(4, 5, 3)) - [0, 2, 2]
    E = rng.normal(size=(4, 5, 3)) * 0.2 + [0, 0, 1]
    U, N = plate_for_exit(V, E, C)
    np.testing.assert_allclose(rebound_velocity(V, U, N, C), E, atol=1e-12)
    mu = np.full((4, 5), 0.02)
    U, N = plate_for_exit(V, E, C, mu)
    np.testing.assert_allclose(rebound_velocity(V, U, N, C, mu), E, atol=1e-12)


def test_the_finite_contact_moves_the_ball_with_the_plate_and_gravity_along_it():
    v, u = np.array([0.0, -2.0, -4.0]), np.array([0.0, -0.9, -1.6])
    exit_velocity = np.array([0.0, 0.0, 1.0])
    u, n = plate_for_exit(v, exit_velocity, C)
    g = np.array([0.0, 0.0, -9.81])
    sep = separation(0.5, np.array([0.5, 0.2, 1.0]), v, u, n, C, 0.012, g)
    assert sep.t == pytest.approx(0.512)
    np.testing.assert_allclose(sep.position, [0.5, 0.2, 1.0] + u * 0.012)
    g_along = g - (g @ n) * n
    np.testing.assert_allclose(sep.velocity, exit_velocity + g_along * 0.012, atol=1e-12)


def test_the_effective_mass_of_an_arm(robot):
    from ballcatch.robot import DynamicsModel

    dynamics = DynamicsModel(robot)
    J = robot.jacobian(robot.ready)
    B = dynamics.mass_matrix(robot.ready)
    up = np.array([0.0, 0.0, 1.0])
    m = effective_mass(J[:3], B, up)
    assert 1.0 < m < 200.0
    # an impulse j along n changes the plate velocity by j / m along n (no joint torque)
    dq = np.linalg.solve(B, J[:3].T @ up)
    assert (J[:3] @ dq) @ up == pytest.approx(1.0 / m)
