"""Bounces seen by the F/T sensor: a resting ball's chatter is not a bounce, a gap of
``bounce_gap`` is; the balancing law holds tilt and shift while the ball is in the air (and
stops the integrated tilt at its bound)."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.config import ScenarioConfig
from ballcatch.control.plate_balancer import PlateBalancer
from ballcatch.robot import load_robot


def _balancer():
    return PlateBalancer(ScenarioConfig(), load_robot())


def test_chatter_of_a_resting_ball_is_not_a_bounce():
    b = _balancer()
    t = 0.0
    for gap in (3, 13, 1, 8, 13, 2):  # ms without force, as a resting ball chatters
        for _ in range(20):
            b._track_contact(t, True)
            t += 0.001
        for _ in range(gap):
            b._track_contact(t, False)
            t += 0.001
    assert b.bounces == [] and not b.airborne


def test_a_gap_of_bounce_gap_is_a_bounce_from_the_last_press():
    b = _balancer()
    for k in range(10):
        b._track_contact(k * 0.001, True)
    left = 0.009
    landed = [b._track_contact(left + k * 0.001, False) for k in range(1, 40)]
    assert not any(landed)
    assert b.airborne
    assert b.bounces == [pytest.approx(left)]
    assert b._track_contact(0.06, True)  # lands: True once
    assert not b.airborne and not b._track_contact(0.061, True)


def test_no_bounce_before_the_ball_first_pressed():
    b = _balancer()
    for k in range(100):
        b._track_contact(k * 0.001, False)
    assert b.bounces == [] and not b.airborne


def test_the_law_holds_tilt_and_shift_while_the_ball_is_in_the_air():
    b = _balancer()
    b.tilt.y, b.tilt.rate = np.array([0.02, -0.01]), np.array([0.3, 0.2])
    b.shift.y, b.shift.rate = np.array([0.01, 0.0]), np.array([0.1, 0.0])
    b.airborne = True
    level = np.array([0.0, 0.0, -9.81])
    for _ in range(600):
        b._law(level, (b.tilt.y.copy(), b.tilt.rate.copy()))
    np.testing.assert_allclose(b.tilt.rate, 0.0, atol=1e-5)
    np.testing.assert_allclose(b.shift.rate, 0.0, atol=1e-5)
    # it stopped where the motion took it (0.3 rad/s for about 0.05 s), not back at zero
    assert 0.02 < b.tilt.y[0] < 0.04


def test_the_integrated_tilt_stops_at_its_bound_and_slides_along_it():
    b = _balancer()
    b.tilt.y, b.tilt.rate = np.array([0.2, 0.0]), np.array([1.0, 1.0])
    b.tilt.accelerate(np.zeros(2), 0.1, 0.25)
    assert np.linalg.norm(b.tilt.y) == pytest.approx(0.25)
    outward = b.tilt.y / 0.25
    assert b.tilt.rate @ outward == pytest.approx(0.0, abs=1e-12)  # no more outward motion
    assert abs(b.tilt.rate[1] - b.tilt.rate[0]) > 0.5  # the motion along the bound is kept
