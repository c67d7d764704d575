"""The paper's recursive least squares, eq. (1)-(3)."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.estimation.prediction import ParabolicPrediction
from ballcatch.estimation.rls import PaperRLS, batch_least_squares
from ballcatch.perception.measurement import BallMeasurement

G = np.array([0.0, 0.0, -9.81])


def measurements(times, positions):
    return [
        BallMeasurement(seq=i, t_capture=t, t_arrival=t + 0.01, position=p, quality=1.0)
        for i, (t, p) in enumerate(zip(times, positions, strict=True))
    ]


def parabola(t, p0=(0.5, 2.6, 1.5), v0=(0.1, -4.0, 2.5), t0=0.0):
    s = np.asarray(t)[:, None] - t0
    return np.asarray(p0) + np.asarray(v0) * s + 0.5 * G * s**2


def test_recursive_equals_batch_least_squares(rng):
    t_a = 0.03
    times = t_a + np.arange(30) / 150.0
    positions = parabola(times) + rng.normal(0, 0.004, (30, 3))
    rls = PaperRLS(G, t_a)
    for k, m in enumerate(measurements(times, positions), start=1):
        assert rls.update(m)
        if k >= 2:
            batch = batch_least_squares(G, t_a, times[:k], positions[:k])
            np.testing.assert_allclose(rls.m, batch, atol=1e-9, rtol=0)


def test_noise_free_parabola_is_recovered_exactly():
    t_a = 0.1
    times = t_a + np.arange(15) / 150.0
    rls = PaperRLS(G, t_a)
    for m in measurements(times, parabola(times)):
        rls.update(m)
    prediction = rls.prediction()
    future = np.linspace(0.2, 1.0, 9)
    np.testing.assert_allclose(prediction.position(future), parabola(future), atol=1e-10)
    np.testing.assert_allclose(prediction.velocity(0.5), parabola_velocity(0.5), atol=1e-9)
    np.testing.assert_allclose(prediction.acceleration(0.7), G)


def parabola_velocity(t, v0=(0.1, -4.0, 2.5)):
    return np.asarray(v0) + G * t


def test_out_of_order_measurements_are_refused():
    rls = PaperRLS(G, 0.0)
    ms = measurements([0.0, 0.01, 0.005], parabola([0.0, 0.01, 0.005]))
    assert rls.update(ms[0]) and rls.update(ms[1])
    assert not rls.update(ms[2])
    assert rls.prediction() is not None and rls.n == 2


def test_prediction_covariance_shrinks_with_more_samples(rng):
    rls = PaperRLS(G, 0.0)
    times = np.arange(40) / 150.0
    variances = []
    for k, m in enumerate(measurements(times, parabola(times) + rng.normal(0, 0.003, (40, 3)))):
        rls.update(m)
        if k in (9, 39):
            variances.append(rls.prediction().covariance(0.8)[1, 1])
    assert variances[1] < variances[0] / 3


def test_parabola_crossings():
    pred = ParabolicPrediction(0.0, [0.5, 2.6, 1.5], [0.0, -4.0, 2.5], G)
    t = pred.time_at_height(1.0)
    assert pred.position(t)[2] == pytest.approx(1.0) and pred.velocity(t)[2] < 0
    t_plane = pred.time_at_plane([0.0, 0.5, 0.0], [0.0, 1.0, 0.0])
    assert t_plane == pytest.approx(2.1 / 4.0)
    times, points = pred.inside_region([0.3, -0.2, 0.6], [0.7, 0.6, 1.4])
    assert len(times) > 10 and np.all(points[:, 1] <= 0.6)
    assert pred.time_at_height(5.0) is None
