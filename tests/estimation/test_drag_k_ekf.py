"""The drag EKF that estimates the drag constant (``drag_ekf_k``): consistency and convergence
on simulated flights whose true drag is 0.5x-2x the prior, selection by name."""

from __future__ import annotations

import numpy as np
import pytest
from flights import G, K, drag_flight, stream
from scipy.stats import chi2

from ballcatch.config import ScenarioConfig, replace
from ballcatch.estimation.ekf import DragEKF, DragEstimatingEKF, DragKParameters
from ballcatch.estimation.pipeline import ThrowEstimator, make_estimator
from ballcatch.estimation.prediction import DragPrediction

STD = (0.002, 0.006, 0.002)


@pytest.mark.parametrize("factor", [0.5, 1.0, 2.0])
def test_covariance_is_consistent_and_k_converges(rng, factor):
    """20 noisy 1.1 s flights with true k = factor x the prior, no model error: the mean NEES
    of the 7-state at the end lies in the two-sided 95 % chi-square band for 20 runs, the mean
    NIS over every update in the 3-dof band, and k ends within 5 % of the truth."""
    times = np.arange(0, 1.1, 1 / 150)
    positions, velocities = drag_flight(times, k=factor * K)
    truth = np.concatenate([positions[-1], velocities[-1], [factor * K]])
    runs, nees, nis, ks = 20, [], [], []
    for _ in range(runs):
        noisy = positions + rng.normal(0, STD, positions.shape)
        ekf = DragEstimatingEKF(G, DragKParameters(drag_k=K, measurement_std=STD, accel_noise=0.0))
        for m in stream(times, noisy):
            ekf.update(m)  # a few are gated (99.9 % gate, 3300 updates)
            if ekf.mahalanobis2 is not None and m.seq > 10:
                nis.append(ekf.mahalanobis2)
            ekf.mahalanobis2 = None
        error = ekf.x - truth
        nees.append(error @ np.linalg.solve(ekf.P, error))
        ks.append(ekf.drag_k)
    low, high = chi2.ppf([0.025, 0.975], 7 * runs) / runs
    assert low < np.mean(nees) < high
    low, high = chi2.ppf([0.025, 0.975], 3 * len(nis)) / len(nis)
    assert low < np.mean(nis) < high
    assert abs(np.mean(ks) / (factor * K) - 1) < 0.05


def test_prediction_uses_the_estimated_k_and_k_stays_bounded(rng):
    times = np.arange(0, 0.6, 1 / 150)
    positions, _ = drag_flight(times, k=2 * K)
    ekf = DragEstimatingEKF(G, DragKParameters(drag_k=K, measurement_std=STD, accel_noise=0.0))
    for m in stream(times, positions + rng.normal(0, STD, positions.shape)):
        ekf.update(m)
    pred = ekf.prediction()
    assert isinstance(pred, DragPrediction) and pred.drag_k == ekf.drag_k
    assert abs(ekf.drag_k - 2 * K) < 0.2 * K
    ekf.x[6] = -1.0  # the clamp after an update: [0, drag_k_max]
    ekf._constrain()
    assert ekf.x[6] == 0.0
    ekf.x[6] = 5.0
    ekf._constrain()
    assert ekf.x[6] == ekf.params.drag_k_max
    ekf.start_from(0.0, np.zeros(6), np.eye(6))  # an impact prior: k from the prior
    assert ekf.x.shape == (7,) and ekf.P[6, 6] == pytest.approx(K**2)


def test_selectable_by_name_and_the_default_unchanged():
    cfg = ScenarioConfig()
    assert cfg.estimation.estimator == "drag_ekf"
    assert type(make_estimator("drag_ekf", cfg, 0.0)) is DragEKF
    est = make_estimator("drag_ekf_k", cfg, 0.0)
    assert isinstance(est, DragEstimatingEKF) and est.drag_k == pytest.approx(K, rel=1e-2)
    cfg_k = replace(cfg, estimation=replace(cfg.estimation, estimator="drag_ekf_k"))
    times = np.arange(0, 0.4, 1 / 150)
    positions, _ = drag_flight(times, p0=(0.5, 2.6, 0.6))
    te = ThrowEstimator(cfg_k)
    for m in stream(times, positions):
        te.update(m)
    assert isinstance(te.estimator, DragEstimatingEKF)
    assert te.prediction_at_tb() is not None and te.latest().drag_k == te.estimator.drag_k
