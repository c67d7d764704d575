"""Throw triggers and the impact model A2."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.estimation.impact import predict_bounce, reflect, vertical_rebound_normal
from ballcatch.estimation.prediction import ParabolicPrediction
from ballcatch.estimation.trigger import GravityTrigger, HeightTrigger
from ballcatch.perception.measurement import BallMeasurement

G = np.array([0.0, 0.0, -9.81])


def m(t, z, y=1.0):
    return BallMeasurement(seq=0, t_capture=t, t_arrival=t, position=[0.5, y, z], quality=1.0)


def test_height_trigger_fires_on_the_first_of_two_measurements_above():
    trigger = HeightTrigger(0.5)
    heights = [0.3, 0.4, 0.45, 0.55, 0.6, 0.7]
    fired = [trigger.update(m(i / 150, z)) for i, z in enumerate(heights)]
    assert fired == [False, False, False, False, True, True]
    assert trigger.t_a == pytest.approx(3 / 150)


def test_height_trigger_ignores_a_single_outlier():
    trigger = HeightTrigger(0.5)
    for i, z in enumerate([0.3, 2.0, 0.31, 0.32]):
        assert not trigger.update(m(i / 150, z))
    assert trigger.t_a is None


def flight(times, z0=1.2, vz=2.0):
    return z0 + vz * times - 0.5 * 9.81 * times**2


def test_gravity_trigger_recognises_free_flight(rng):
    trigger = GravityTrigger()
    times = np.arange(20) / 150
    heights = flight(times) + rng.normal(0, 0.002, 20)
    fired = [trigger.update(m(t, z)) for t, z in zip(times, heights, strict=True)]
    assert fired.index(True) == 7  # the first full window of 8
    assert trigger.t_a == 0.0
    assert trigger.last_acceleration == pytest.approx(-9.81, abs=4.0)


def test_gravity_trigger_tolerates_one_outlier_but_not_a_hand(rng):
    times = np.arange(8) / 150
    heights = flight(times) + rng.normal(0, 0.002, 8)
    heights[4] += 0.08
    trigger = GravityTrigger()
    assert [trigger.update(m(t, z)) for t, z in zip(times, heights, strict=True)][-1]
    # the ball carried up by a hand: accelerating upwards, not falling freely
    lifted = 1.0 + 0.5 * 15.0 * times**2
    trigger = GravityTrigger()
    assert not any(trigger.update(m(t, z)) for t, z in zip(times, lifted, strict=True))


def test_mirror_reflection_keeps_the_angle_and_scales_by_c_r():
    v = np.array([0.0, -3.0, -4.0])
    n = np.array([0.0, 0.0, 1.0])
    out = reflect(v, n, 0.8)
    np.testing.assert_allclose(out, [0.0, -2.4, 3.2])
    normal_only = reflect(v, n, 0.8, model="normal_only")
    np.testing.assert_allclose(normal_only, [0.0, -3.0, 3.2])


def test_paper_normal_sends_the_ball_straight_up(rng):
    for _ in range(20):
        v = rng.normal(size=3) + np.array([0.0, -3.0, -2.0])
        n = vertical_rebound_normal(v, G)
        out = reflect(v, n, 0.8)
        np.testing.assert_allclose(out / np.linalg.norm(out), [0.0, 0.0, 1.0], atol=1e-12)
        assert np.linalg.norm(out) == pytest.approx(0.8 * np.linalg.norm(v))


def test_predict_bounce_on_a_tilted_plate():
    pred = ParabolicPrediction(0.0, [0.5, 1.2, 1.5], [0.0, -2.5, 0.5], G)
    t_guess = pred.time_at_height(0.9)
    v_in = pred.velocity(t_guess)
    n = vertical_rebound_normal(v_in, G)
    plate_centre = pred.position(t_guess) - 0.119 * n
    bounce = predict_bounce(pred, plate_centre, n, 0.119, 0.8)
    assert bounce.t_r == pytest.approx(t_guess, abs=1e-6)
    np.testing.assert_allclose(bounce.velocity_out[:2], 0.0, atol=1e-6)
    assert bounce.after.velocity(bounce.t_r)[2] > 0
    assert predict_bounce(pred, [0.5, 1.2, 5.0], [0, 0, -1.0], 0.119, 0.8) is None
