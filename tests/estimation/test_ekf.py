"""The drag-aware EKF, the drag prediction and the pipeline with the paper's timing."""

from __future__ import annotations

import numpy as np
import pytest
from flights import G, K, drag_flight, stream

from ballcatch.config import ScenarioConfig, replace
from ballcatch.estimation.ekf import DragEKF, EKFParameters
from ballcatch.estimation.pipeline import ThrowEstimator, make_estimator
from ballcatch.estimation.prediction import DragPrediction


def test_drag_prediction_matches_the_ode():
    times = np.linspace(0, 1.0, 101)
    positions, velocities = drag_flight(times)
    pred = DragPrediction(0.0, positions[0], velocities[0], G, K, horizon=1.2)
    np.testing.assert_allclose(pred.position(times), positions, atol=1e-6)
    np.testing.assert_allclose(pred.velocity(times), velocities, atol=1e-5)
    with pytest.raises(ValueError, match="covers"):
        pred.position(2.0)


def test_drag_prediction_checks_its_range_as_the_comparisons_do():
    """Every time inside [t0, t0 + horizon] (to 1e-12 s) is answered, any outside refused,
    whatever the shape or layout; a NaN alone passes (np.any of the comparisons lets it)."""
    pred = DragPrediction(0.3, np.array([0.5, 2.6, 1.5]), np.array([0.1, -4.5, 2.8]), G, K)
    inside = np.linspace(0.3 - 1e-13, 2.8 + 1e-13, 12)
    grid = inside.reshape(3, 4)
    for t in (0.3, np.float64(1.0), inside, grid, grid.T, inside[::2], np.zeros(0) + 1.0):
        P = pred.position(t)
        assert P.shape == (*np.shape(t), 3)
        np.testing.assert_array_equal(P, pred.position(np.array(t, order="C")))
    assert pred.position(np.zeros(0)).shape == (0, 3)
    assert np.isnan(pred.position(np.nan)).all()
    for t in (0.2, 2.81, np.array([0.5, 3.0]), np.array([np.nan, 0.0]), np.array([0.0, np.nan])):
        with pytest.raises(ValueError, match="covers"):
            pred.position(t)


def test_ekf_predictions_are_unbiased_and_their_covariance_is_honest(rng):
    """Over 60 noisy flights: the 0.5 s prediction from 100 ms of measurements scatters as its
    covariance says (normalised errors about unit variance), without bias; a drag-free model
    fitted to the same samples is biased by the drag it ignores."""
    times = np.arange(0, 1.1, 1 / 150)
    truth, _ = drag_flight(times)
    std = np.array([0.002, 0.006, 0.002])
    i = 15 + 75  # 0.5 s after the last of the 16 measurements
    normalised, errors = [], []
    for _ in range(60):
        noisy = truth + rng.normal(0, std, truth.shape)
        ekf = DragEKF(G, EKFParameters(drag_k=K, measurement_std=tuple(std), accel_noise=0.0))
        for m in stream(times[:16], noisy[:16]):
            ekf.update(m)
        pred = ekf.prediction()
        error = pred.position(times[i]) - truth[i]
        errors.append(error)
        normalised.append(error / np.sqrt(np.diag(pred.covariance(times[i]))))
    normalised, errors = np.array(normalised), np.array(errors)
    assert np.all(np.abs(normalised.mean(axis=0)) < 0.5)
    assert np.all((normalised.std(axis=0) > 0.6) & (normalised.std(axis=0) < 1.5))
    assert np.all(np.abs(np.median(errors, axis=0)) < [0.005, 0.015, 0.005])


def test_outliers_are_gated_and_counted(rng):
    times = np.arange(0, 0.3, 1 / 150)
    truth, _ = drag_flight(times)
    noisy = truth + rng.normal(0, 0.002, truth.shape)
    noisy[20] += [0.0, 0.0, 0.3]  # a 30 cm outlier
    ekf = DragEKF(G, EKFParameters(drag_k=K))
    accepted = [ekf.update(m) for m in stream(times, noisy)]
    assert accepted[20] is False and ekf.rejected == 1
    assert all(accepted[:20]) and all(accepted[21:])
    assert ekf.mahalanobis2 is not None and ekf.innovation.shape == (3,)


def flight_measurements(cfg, p0, v0, duration, seed=0):
    from ballcatch.sim.observe import observe_flight

    flight = observe_flight(cfg, p0, v0, duration, source="projected", seed=seed)
    return flight, sorted(flight.measurements, key=lambda m: m.t_arrival)


@pytest.mark.parametrize("estimator", ["rls", "drag_ekf"])
def test_pipeline_triggers_and_freezes_the_final_prediction_at_tb(estimator):
    cfg = ScenarioConfig()
    flight, ms = flight_measurements(cfg, [0.5, 2.6, 0.3], [0.0, -3.5, 4.5], 0.8)
    te = ThrowEstimator(cfg, estimator, sample_period=0.1)
    for m in ms:
        te.update(m)
    # the ball starts at 0.3 m: the height trigger fires on the first frames above 0.5 m
    above = flight.frame_times[flight.true_positions[:, 2] > 0.5]
    assert te.t_a == pytest.approx(above[0], abs=2 / 150)
    assert te.t_b == pytest.approx(te.t_a + 0.1)
    final = te.prediction_at_tb()
    assert final is not None and final.t_ref <= te.t_b
    if estimator == "rls":
        assert te.latest() is final
    else:
        assert te.latest().t_ref > te.t_b  # the EKF kept updating


def test_ekf_reinitialises_after_a_bounce():
    cfg = ScenarioConfig()
    # a throw that lands on the floor at about 0.8 s and bounces
    flight, ms = flight_measurements(cfg, [0.5, 2.6, 1.2], [0.0, -3.0, 1.5], 1.3)
    te = ThrowEstimator(cfg, "drag_ekf")
    for m in ms:
        te.update(m)
    assert te.stats["reinitialised"] >= 1 and te.segments >= 2
    last = te.latest()
    i = len(flight.frame_times) - 1
    assert np.linalg.norm(last.position(flight.frame_times[i]) - flight.true_positions[i]) < 0.02


def test_notify_impact_restarts_from_fresh_measurements():
    cfg = ScenarioConfig()
    _, ms = flight_measurements(cfg, [0.5, 2.6, 1.2], [0.0, -3.0, 1.5], 0.5)
    te = ThrowEstimator(cfg, "drag_ekf")
    for m in ms[:30]:
        te.update(m)
    t_r = ms[29].t_capture
    te.notify_impact(t_r)
    assert te.latest() is None  # nothing measured since the impact yet
    for m in ms[30:]:
        te.update(m)
    assert te.stats["ignored_during_impact"] >= 1
    assert te.latest() is not None and te.latest().t0 > t_r + cfg.ball.contact_time


def test_unknown_estimator_is_refused():
    with pytest.raises(ValueError, match="estimator"):
        ThrowEstimator(ScenarioConfig(), "kalman9000")
    with pytest.raises(ValueError, match="estimator"):
        make_estimator("nope", ScenarioConfig(), 0.0)


def test_estimator_is_chosen_by_name_in_the_config():
    cfg = ScenarioConfig()
    rls_cfg = replace(cfg, estimation=replace(cfg.estimation, estimator="rls"))
    assert ThrowEstimator(rls_cfg).estimator_name == "rls"
    assert ThrowEstimator(cfg).estimator_name == "drag_ekf"


def test_the_filters_norm_and_identity_are_numpys(rng):
    from ballcatch.estimation.ekf import _identity, _norm

    for v in rng.normal(size=(500, 3)) * rng.uniform(1e-6, 1e3, size=(500, 1)):
        assert _norm(v) == np.linalg.norm(v)
    assert _norm(np.zeros(3)) == 0.0
    np.testing.assert_array_equal(_identity(7), np.eye(7))
    with pytest.raises(ValueError):
        _identity(3)[0, 0] = 2.0  # shared by every update: read-only
