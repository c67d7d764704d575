"""The plate filter's compiled Kalman step against its numpy reference, on random inputs: bit
for bit where numpy's (OpenBLAS's) small matrix products sum as the kernel does (fused
multiply-adds, `plate_kernels`), else to rounding."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.control import plate_kernels
from ballcatch.control.plate_estimator import (
    _H_FT,
    _H_VISION,
    PlateFilterNoise,
    predict_reference,
    process_noise,
    update_reference,
)

NOISE = PlateFilterNoise()


def _numpy_sums_fused() -> bool:
    """Whether numpy's (3, 3) products on this machine give the fused order's bits."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
        fused = np.empty((3, 3))
        plate_kernels._matmul3(A, B, fused)
        if not np.array_equal(A @ B, fused):
            return False
    return True


def _expect_equal(kernel, reference):
    if _numpy_sums_fused():
        np.testing.assert_array_equal(kernel, reference)
        assert np.array_equal(np.signbit(kernel), np.signbit(reference))
    else:  # another BLAS kernel: the same arithmetic, summed in another order
        np.testing.assert_allclose(kernel, reference, rtol=1e-12, atol=1e-18)


def _random_state(rng, k):
    x = rng.normal(size=(2, 3)) * 0.1
    M = rng.normal(size=(2, 3, 3))
    P = M @ M.transpose(0, 2, 1) * 1e-4
    if k % 3 == 0:  # the prior's zeros (`PlateBallFilter.start`): signed zeros must agree
        P[:, 0, 2] = P[:, 2, 0] = P[:, 1, 2] = P[:, 2, 1] = 0.0
        x[:, 1] = 0.0
    return x, P


@pytest.mark.parametrize("H", [_H_FT, _H_VISION, (0.3, -1.2, 0.7)])
def test_the_kalman_step_is_the_numpy_filter(H):
    rng = np.random.default_rng(0)
    for k in range(300):
        x, P = _random_state(rng, k)
        dt = 0.001 if k % 2 else float(rng.uniform(1e-5, 0.003))
        accel = rng.normal(size=2)
        z, variance = rng.normal(size=2) * 0.1, rng.uniform(1e-6, 1e-4, 2)
        x_before, P_before = x.copy(), P.copy()
        kx, kP = plate_kernels.kalman_step(
            x, P, dt, accel, process_noise(NOISE, dt), H, z, variance, True
        )
        rx, rP = predict_reference(x, P, dt, accel, NOISE)
        for axis in range(2):
            rx, rP = update_reference(rx, rP, axis, np.array(H), float(z[axis]), variance[axis])
        _expect_equal(kx, rx)
        _expect_equal(kP, rP)
        np.testing.assert_array_equal(x, x_before)  # the inputs are left as they were
        np.testing.assert_array_equal(P, P_before)


def test_without_a_measurement_or_time_the_step_only_predicts_or_does_nothing():
    rng = np.random.default_rng(1)
    x, P = _random_state(rng, 1)
    accel, nothing = rng.normal(size=2), np.zeros(2)
    kx, kP = plate_kernels.kalman_step(
        x, P, 0.001, accel, process_noise(NOISE, 0.001), _H_FT, nothing, nothing, False
    )
    rx, rP = predict_reference(x, P, 0.001, accel, NOISE)
    _expect_equal(kx, rx)
    _expect_equal(kP, rP)
    kx, kP = plate_kernels.kalman_step(x, P, 0.0, accel, (0.0,) * 4, _H_FT, nothing, nothing, False)
    np.testing.assert_array_equal(kx, x)
    np.testing.assert_array_equal(kP, P)
