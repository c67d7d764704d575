"""The drag EKF's compiled prediction and correction against their numpy forms, on random
inputs: bit for bit where numpy's (OpenBLAS's) small products sum as the kernels do (fused
multiply-adds in a matrix product, plain sums in a dot product and in the gain times the
innovation, `ekf_kernels`), else to rounding; and the filter run on the kernels against the
filter run on the numpy forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flights import G, K, drag_flight, stream

from ballcatch.estimation import ekf, ekf_kernels
from ballcatch.estimation.ekf import (
    DragEKF,
    DragEstimatingEKF,
    DragKParameters,
    EKFParameters,
    correct_reference,
    predict_reference,
)

STD = (0.002, 0.006, 0.002)


def _numpy_sums_as_the_kernels() -> bool:
    """Whether numpy's small products on this machine give the kernels' order's bits."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        A, B = rng.normal(size=(6, 6)), rng.normal(size=(6, 6))
        if not np.array_equal(A @ B, ekf_kernels._matmul(A, B, False)):
            return False
        v = rng.normal(size=3)
        if math.sqrt(v.dot(v)) != ekf_kernels._norm3(v):
            return False
        K_f, w = np.asfortranarray(rng.normal(size=(6, 3))), rng.normal(size=3)
        plain = [0.0 + row[0] * w[0] + row[1] * w[1] + row[2] * w[2] for row in K_f]
        if not np.array_equal(K_f @ w, plain):
            return False
    return True


def _expect_equal(kernel, reference):
    if _numpy_sums_as_the_kernels():
        np.testing.assert_array_equal(kernel, reference)
        assert np.array_equal(np.signbit(kernel), np.signbit(reference))
    else:  # another BLAS kernel: the same arithmetic, summed in another order
        np.testing.assert_allclose(kernel, reference, rtol=1e-11, atol=1e-18)


def _random_state(rng, n: int, case: int) -> tuple[np.ndarray, np.ndarray]:
    """A state (n,) of a ball in flight (k in the 7th entry) and an SPD covariance (n, n);
    some with the initial fit's zeros (no correlation across axes), some at rest."""
    x = np.concatenate([rng.normal(size=3), rng.normal(size=3) * 5.0, rng.uniform(0, 0.2, 1)])
    x = x[:n]
    M = rng.normal(size=(n, n)) * np.exp(rng.uniform(-8, 0, n))
    P = M @ M.T
    if case % 4 == 0:  # the initial fit's covariance: each axis's (p, v) block alone
        mask = np.zeros((n, n), dtype=bool)
        for i in range(3):
            mask[np.ix_([i, i + 3], [i, i + 3])] = True
        if n == 7:
            mask[6, 6] = True
        P = np.where(mask, P, 0.0)
    if case % 7 == 0:
        x[3:6] = 0.0  # at rest: no drag Jacobian
    return x, P


def _noise(rng, dt: float) -> tuple[float, float, float, float]:
    q = float(rng.uniform(0.0, 1.0)) ** 2
    return q * dt**3 / 3, q * dt**2 / 2, q * dt, float(rng.uniform(0, 1e-4)) ** 2 * dt


@pytest.mark.parametrize("n", [6, 7])
def test_the_prediction_is_the_numpy_one(n):
    rng = np.random.default_rng(n)
    for case in range(400):
        x, P = _random_state(rng, n, case)
        k = float(x[6]) if n == 7 else float(rng.uniform(0.0, 0.2))
        dt = float(rng.choice([1 / 150, 1 / 60])) if case % 2 else float(rng.uniform(1e-4, 0.05))
        noise = _noise(rng, dt)
        x_before, P_before = x.copy(), P.copy()
        kx, kP = ekf_kernels.predict(x, P, G, k, dt, noise)
        rx, rP = predict_reference(x, P, G, k, dt, noise)
        _expect_equal(kx, rx)
        _expect_equal(kP, rP)
        np.testing.assert_array_equal(x, x_before)  # the inputs are left as they were
        np.testing.assert_array_equal(P, P_before)


@pytest.mark.parametrize("n", [6, 7])
def test_the_correction_is_the_numpy_one(n):
    rng = np.random.default_rng(10 + n)
    R = np.diag(np.square(STD))
    for case in range(400):
        x, P = _random_state(rng, n, case)
        S = P[:3, :3] + R
        innovation = rng.normal(size=3) * 0.01
        gain_t = np.linalg.solve(S, P[:3, :])
        x_before, P_before = x.copy(), P.copy()
        kx, kP = ekf_kernels.correct(x, P, gain_t, innovation, R)
        rx, rP = correct_reference(x, P, gain_t, innovation, R)
        _expect_equal(kx, rx)
        _expect_equal(kP, rP)
        np.testing.assert_array_equal(x, x_before)
        np.testing.assert_array_equal(P, P_before)


def test_the_direct_solve_is_numpys():
    rng = np.random.default_rng(3)
    for _ in range(200):
        M = rng.normal(size=(3, 3))
        S = M @ M.T + np.diag(rng.uniform(1e-6, 1e-3, 3))
        b, B = rng.normal(size=3), rng.normal(size=(3, 7))
        np.testing.assert_array_equal(ekf._solve(S, b), np.linalg.solve(S, b))
        np.testing.assert_array_equal(ekf._solve(S, B), np.linalg.solve(S, B))


def test_a_singular_innovation_covariance_still_raises():
    f = DragEKF(G, EKFParameters(drag_k=K, measurement_std=STD, accel_noise=0.0))
    f.start_from(0.0, np.array([0.0, 0.0, 1.0, 0.0, 1.0, 3.0]), np.zeros((6, 6)))
    f.R = np.zeros((3, 3))  # S = 0: no prior spread, no process noise, no measurement noise
    (m,) = stream([0.01], [np.array([0.0, 0.01, 1.03])])
    with pytest.raises(np.linalg.LinAlgError), np.errstate(invalid="ignore"):
        f.update(m)


@pytest.mark.parametrize("make", [DragEKF, DragEstimatingEKF])
def test_the_filter_on_the_kernels_is_the_filter_on_numpy(monkeypatch, make):
    """A noisy flight with an outlier (gated) through the filter twice: on the kernels and on
    the numpy forms; every state, covariance and Mahalanobis distance alike."""
    rng = np.random.default_rng(5)
    times = np.arange(0, 0.8, 1 / 150)
    positions, _ = drag_flight(times)
    noisy = positions + rng.normal(0, STD, positions.shape)
    noisy[40] += 0.3
    params = (DragKParameters if make is DragEstimatingEKF else EKFParameters)(
        drag_k=K, measurement_std=STD
    )

    def run():
        f, out = make(G, params), []
        for m in stream(times, noisy):
            accepted = f.update(m)
            out.append((accepted, f.x.copy() if f.x is not None else None, f.mahalanobis2))
            if f.P is not None:
                out.append(f.P.copy())
        assert f.rejected >= 1
        return out

    compiled = run()
    monkeypatch.setattr(ekf_kernels, "predict", predict_reference)
    monkeypatch.setattr(ekf_kernels, "correct", correct_reference)
    reference = run()
    assert len(compiled) == len(reference)
    for a, b in zip(compiled, reference, strict=True):
        if isinstance(a, tuple):
            assert a[0] == b[0] and (a[1] is None) == (b[1] is None)
            if a[1] is not None:
                _expect_equal(a[1], b[1])
            if a[2] is not None:
                _expect_equal(np.array(a[2]), np.array(b[2]))
        else:
            _expect_equal(a, b)
