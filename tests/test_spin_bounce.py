"""The spinning ball's bounce (ballcatch.spin_bounce): its limits and what it conserves."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.impact import rebound_velocity
from ballcatch.spin_bounce import slip_velocity, spin_rebound

R, ALPHA = 0.119, 2.0 / 3.0
UP = np.array([0.0, 0.0, 1.0])


def _random_case(rng: np.random.Generator):
    normal = rng.normal(size=3)
    normal /= np.linalg.norm(normal)
    velocity = rng.normal(scale=3.0, size=3)
    velocity -= (abs(velocity @ normal) + 0.5) * normal + (velocity @ normal) * normal
    return velocity, rng.normal(scale=20.0, size=3), normal


def _contact_angular_momentum(v, w, n):
    """Per unit mass, about the contact point: alpha r^2 w + (r n) x v."""
    return ALPHA * R**2 * w + np.cross(R * n, v)


def test_without_spin_or_slip_it_is_the_normal_law():
    v, n = np.array([0.0, 0.0, -4.0]), np.array([0.1, -0.2, 1.0])
    n = n / np.linalg.norm(n)
    v = -4.0 * n
    out = spin_rebound(v, np.zeros(3), n, R, 0.8, 0.4, 0.6)
    np.testing.assert_allclose(out.velocity, rebound_velocity(v, np.zeros(3), n, 0.8), atol=1e-12)
    np.testing.assert_allclose(out.angular_velocity, 0.0, atol=1e-12)


@pytest.mark.parametrize("friction", [0.05, 0.6, 10.0])
def test_angular_momentum_about_the_contact_point_is_kept(friction):
    rng = np.random.default_rng(28)
    for _ in range(200):
        v, w, n = _random_case(rng)
        out = spin_rebound(v, w, n, R, 0.8, 0.5, friction, ALPHA)
        before = _contact_angular_momentum(v, w, n)
        after = _contact_angular_momentum(out.velocity, out.angular_velocity, n)
        np.testing.assert_allclose(after, before, atol=1e-12)


def test_gripping_reverses_the_slip_by_the_tangential_restitution():
    rng = np.random.default_rng(1)
    for e_t in (-0.63, 0.0, 0.3, 1.0):
        v, w, n = _random_case(rng)
        out = spin_rebound(v, w, n, R, 0.8, e_t, friction=100.0, inertia_factor=ALPHA)
        assert out.gripped
        np.testing.assert_allclose(
            slip_velocity(out.velocity, out.angular_velocity, n, R),
            -e_t * slip_velocity(v, w, n, R),
            atol=1e-12,
        )


def test_a_sliding_bounce_takes_mu_times_the_normal_impulse():
    v, w = np.array([0.0, 0.0, -3.0]), np.array([-2 * np.pi * 3.0, 0.0, 0.0])  # 3 rev/s backspin
    out = spin_rebound(v, w, UP, R, 0.8, 0.5, friction=0.1, inertia_factor=ALPHA)
    assert not out.gripped
    tangential = out.velocity - (out.velocity @ UP) * UP
    assert np.linalg.norm(tangential) == pytest.approx(0.1 * 1.8 * 3.0)
    assert out.velocity[2] == pytest.approx(0.8 * 3.0)


def test_spin_kicks_the_ball_against_its_bottoms_motion_and_is_lost():
    # 2 rev/s about +x: the ball's bottom moves towards +y, so friction pushes the ball to -y
    v, w = np.array([0.0, 0.0, -3.0]), np.array([2 * np.pi * 2.0, 0.0, 0.0])
    assert slip_velocity(v, w, UP, R)[1] > 0.0
    out = spin_rebound(v, w, UP, R, 0.8, 0.0, friction=10.0, inertia_factor=ALPHA)
    assert out.velocity[1] < 0.0
    assert abs(out.angular_velocity[0]) < abs(w[0])
    np.testing.assert_allclose(slip_velocity(out.velocity, out.angular_velocity, UP, R), 0.0,
                               atol=1e-12)  # fmt: skip
    # rolling off: v_y = -alpha / (1 + alpha) * slip
    assert out.velocity[1] == pytest.approx(-ALPHA / (1 + ALPHA) * R * 2 * np.pi * 2.0)


def test_kinetic_energy_never_grows():
    rng = np.random.default_rng(7)
    for _ in range(300):
        v, w, n = _random_case(rng)
        e_t, mu = rng.uniform(-1, 1), rng.uniform(0, 1)
        out = spin_rebound(v, w, n, R, rng.uniform(0, 1), e_t, mu, ALPHA)

        def energy(v, w):
            return 0.5 * v @ v + 0.5 * ALPHA * R**2 * w @ w

        assert energy(out.velocity, out.angular_velocity) <= energy(v, w) + 1e-9


def test_a_ball_leaving_the_plate_is_left_alone_and_bad_coefficients_are_refused():
    v, w = np.array([1.0, 0.0, 2.0]), np.array([5.0, 0.0, 0.0])
    out = spin_rebound(v, w, UP, R, 0.8, 0.5, 0.6)
    np.testing.assert_array_equal(out.velocity, v)
    np.testing.assert_array_equal(out.angular_velocity, w)
    for kwargs in ({"restitution": 1.2}, {"tangential_restitution": -1.1}, {"friction": -1.0}):
        args = {"restitution": 0.8, "tangential_restitution": 0.5, "friction": 0.6} | kwargs
        with pytest.raises(ValueError, match=next(iter(kwargs))):
            spin_rebound(v, w, UP, R, **args)
