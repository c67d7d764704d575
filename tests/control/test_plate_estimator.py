"""The multi-rate Kalman filter of the ball on the plate: consistency (NEES within its chi-square
bounds) on flights of the model it assumes, delayed camera fusion, and the F/T bias."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from ballcatch.control.plate_estimator import PlateBallFilter, PlateFilterNoise

DT, LATENCY, FRAME = 0.001, 0.012, 1.0 / 150.0
VISION_STD = 0.002


def _run(rng, filter_noise: PlateFilterNoise, true_noise: PlateFilterNoise, seconds=1.0,
         vision=True):  # fmt: skip
    """One synthetic run of the filter's own model; returns (errors (n, 2, 3), P (n, 2, 3, 3))."""
    n = round(seconds / DT)
    x = np.zeros((2, 3))
    x[:, 0] = rng.normal(0.0, 0.02, 2)
    x[:, 1] = rng.normal(0.0, 0.1, 2)
    x[:, 2] = rng.normal(0.0, true_noise.bias, 2)
    f = PlateBallFilter(filter_noise)
    f.start(0.0, x[:, 0] + rng.normal(0, 0.02, 2), x[:, 1] + rng.normal(0, 0.1, 2), 0.02, 0.1)
    qa, qb = true_noise.accel**2, true_noise.bias_walk**2
    Q = np.array([[DT**3 / 3, DT**2 / 2], [DT**2 / 2, DT]]) * qa
    L = np.linalg.cholesky(Q)
    pending, errors, covariances = [], [], []
    next_frame = 0.0
    for k in range(1, n + 1):
        t = k * DT
        u = np.array([0.8 * np.sin(3.0 * t), -0.5 * np.cos(2.0 * t)])  # known input, m/s^2
        for axis in range(2):
            w = L @ rng.standard_normal(2)
            x[axis, 0] += DT * x[axis, 1] + 0.5 * DT * DT * u[axis] + w[0]
            x[axis, 1] += DT * u[axis] + w[1]
            x[axis, 2] += rng.normal(0.0, np.sqrt(qb * DT))
        if vision and t + 1e-12 >= next_frame:
            pending.append((t + LATENCY, t, x[:, 0] + rng.normal(0.0, VISION_STD, 2)))
            next_frame += FRAME
        ft = x[:, 0] + x[:, 2] + rng.normal(0.0, true_noise.ft, 2)
        f.step(t, u, ft)
        while pending and pending[0][0] <= t + 1e-12:
            _, t_capture, z = pending.pop(0)
            assert f.vision(t_capture, z, np.eye(2) * VISION_STD**2)
        errors.append(x - f.x)
        covariances.append(f.P.copy())
    return np.array(errors), np.array(covariances)


def _average_nees(filter_noise, true_noise, runs=40, seed=0):
    rng = np.random.default_rng(seed)
    nees = []
    for _ in range(runs):
        e, P = _run(rng, filter_noise, true_noise)
        per_axis = np.einsum("nai,naij,naj->n", e, np.linalg.inv(P), e)
        nees.append(per_axis)
    return np.mean(nees, axis=0)  # (n,) averaged over runs: 6 dof each


def _share_within_bounds(nees, runs=40, dof=6):
    low, high = chi2.ppf([0.025, 0.975], runs * dof) / runs
    steady = nees[100:]  # after the first 0.1 s
    return float(np.mean((steady > low) & (steady < high)))


def test_the_filter_is_consistent_on_its_own_model():
    noise = PlateFilterNoise(accel=0.3, bias_walk=0.002, ft=0.003, bias=0.003)
    nees = _average_nees(noise, noise)
    assert _share_within_bounds(nees) > 0.9
    assert 5.0 < float(np.mean(nees[100:])) < 7.0  # 6 states: E[NEES] = 6


def test_an_overconfident_filter_fails_the_same_check():
    true = PlateFilterNoise(accel=0.3, bias_walk=0.002, ft=0.003, bias=0.003)
    overconfident = PlateFilterNoise(accel=0.03, bias_walk=0.0002, ft=0.0003, bias=0.003)
    nees = _average_nees(overconfident, true)
    assert _share_within_bounds(nees) < 0.2
    assert float(np.mean(nees[100:])) > 12.0


def test_vision_makes_the_ft_bias_observable():
    noise = PlateFilterNoise(accel=0.3, bias_walk=0.0, ft=0.003, bias=0.005)
    rng = np.random.default_rng(3)
    with_vision, without = [], []
    for _ in range(10):
        e, _ = _run(rng, noise, noise, seconds=1.5)
        with_vision.append(np.abs(e[-1, :, 0]).max())
        e, _ = _run(rng, noise, noise, seconds=1.5, vision=False)
        without.append(np.abs(e[-1, :, 0]).max())
    # without the camera the position carries the whole bias (std 5 mm); with it, ~1 mm
    assert np.median(with_vision) < 0.0015
    assert np.median(without) > 2.0 * np.median(with_vision)


def test_a_delayed_measurement_replays_to_the_same_state_as_one_in_time():
    """Fusing a camera measurement late (with the replay) ends where fusing it at its exposure
    would have: the filter is linear, the replay exact."""
    noise = PlateFilterNoise()
    late, in_time = PlateBallFilter(noise), PlateBallFilter(noise)
    for f in (late, in_time):
        f.start(0.0, np.array([0.05, -0.02]), np.zeros(2), 0.02, 0.1)
    z = np.array([0.048, -0.021])
    for k in range(1, 40):
        t, u = k * DT, np.array([0.3, -0.1])
        ft = np.array([0.05 + 0.001 * k, -0.02])
        for f in (late, in_time):
            f.step(t, u, ft)
        if k == 10:
            in_time.vision(t, z, np.eye(2) * 1e-6)
        if k == 22:
            late.vision(10 * DT, z, np.eye(2) * 1e-6)
    np.testing.assert_allclose(late.x, in_time.x, atol=1e-12)
    np.testing.assert_allclose(late.P, in_time.P, atol=1e-15)


def test_step_before_start_is_an_error():
    with pytest.raises(RuntimeError, match="before start"):
        PlateBallFilter(PlateFilterNoise()).step(0.0, np.zeros(2), None)
