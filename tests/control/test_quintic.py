"""Quintic segments, eq. (9): boundary conditions are met exactly."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.planning.quintic import QuinticSegment, quintic_coefficients


def test_boundary_states_are_met(rng):
    for _ in range(50):
        start = tuple(rng.normal(size=(3, 4)))
        end = tuple(rng.normal(size=(3, 4)))
        t0, T = rng.uniform(-1, 1), rng.uniform(0.05, 2.0)
        seg = QuinticSegment.between(t0, t0 + T, start, end)
        for t, state in ((t0, start), (t0 + T, end)):
            for got, want in zip(seg.evaluate(t), state, strict=True):
                np.testing.assert_allclose(got, want, atol=1e-9)


def test_derivatives_are_consistent(rng):
    seg = QuinticSegment.between(
        0.0, 0.7, tuple(rng.normal(size=(3, 2))), tuple(rng.normal(size=(3, 2)))
    )
    t = np.linspace(0.01, 0.69, 30)
    h = 1e-6
    p_plus, v_plus, _ = seg.evaluate(t + h)
    p_minus, v_minus, _ = seg.evaluate(t - h)
    _, v, a = seg.evaluate(t)
    np.testing.assert_allclose((p_plus - p_minus) / (2 * h), v, atol=1e-6)
    np.testing.assert_allclose((v_plus - v_minus) / (2 * h), a, atol=1e-5)


def test_rest_to_rest_peak_velocity():
    seg = QuinticSegment.between(0.0, 0.4, ([0.0], [0.0], [0.0]), ([1.0], [0.0], [0.0]))
    _, v, a = seg.evaluate(np.linspace(0, 0.4, 4001))
    assert v.max() == pytest.approx(1.875 / 0.4, rel=1e-6)  # 15/8 * distance / T
    assert np.abs(a).max() == pytest.approx(10 / np.sqrt(3) / 0.4**2, rel=1e-4)


def test_outside_the_segment_the_boundary_state_continues():
    seg = QuinticSegment.between(1.0, 2.0, ([0.0], [1.0], [0.0]), ([2.0], [0.0], [0.0]))
    p, v, a = seg.evaluate(3.0)
    np.testing.assert_allclose((p, v, a), ([2.0], [0.0], [0.0]), atol=1e-12)
    p, v, _ = seg.evaluate(0.5)  # before t0: the start state continued backwards
    np.testing.assert_allclose((p, v), ([-0.5], [1.0]), atol=1e-12)


@pytest.mark.parametrize("duration", [0.0, -1.0, float("nan")])
def test_bad_duration(duration):
    with pytest.raises(ValueError, match="duration"):
        quintic_coefficients(duration, 0, 0, 0, 1, 0, 0)


def test_the_compiled_coefficients_are_the_numpy_references_to_the_bit(rng):
    from ballcatch.planning.quintic import quintic_coefficients_reference

    for _ in range(3000):
        duration = rng.choice([np.float64(rng.uniform(1e-4, 2.0)), float(rng.uniform(1e-4, 2.0))])
        states = rng.normal(size=(6, int(rng.integers(1, 8)))) * rng.uniform(0.01, 100.0)
        got = quintic_coefficients(duration, *states)
        assert got.tobytes() == quintic_coefficients_reference(duration, *states).tobytes()
    # other forms (scalars, lists, a non-contiguous view) take the numpy form
    view = rng.normal(size=(6, 12))[:, ::2]
    np.testing.assert_array_equal(
        quintic_coefficients(0.3, *view), quintic_coefficients_reference(0.3, *view)
    )
    assert quintic_coefficients(0.5, 0.0, 0.0, 0.0, [1.0], 0.0, 0.0).shape == (6, 1)
    with pytest.raises(ValueError, match="duration"):
        quintic_coefficients(0.0, *states)


def test_the_compiled_evaluation_is_numpys_to_the_bit(rng):
    """A segment's scalar evaluation inside it (`kernels.quintic_state`) gives the numpy
    form's bits (basis @ coefficients through numpy's BLAS) where that BLAS sums with fused
    multiply-adds, as checked once at first use; within 1e-12 otherwise."""
    from ballcatch.planning.quintic import _compiled_state

    exact = _compiled_state() is not None
    for k in range(3000):
        T = float(rng.uniform(1e-3, 1.0))
        scale = rng.choice([1e-3, 1.0, 30.0])
        start, end = (tuple(rng.normal(size=6) * scale for _ in range(3)) for _ in range(2))
        seg = QuinticSegment.between(0.3, 0.3 + T, start, end)
        t = 0.3 + T * float(rng.choice([0.0, 1.0, rng.uniform()]))
        s = min(max(t - seg.t0, 0.0), seg.t1 - seg.t0)
        got, want = seg.evaluate(t), seg._evaluate_basis(s, t - seg.t0 - s)
        for a, b in zip(got, want, strict=True):
            if exact:
                assert a.tobytes() == b.tobytes()
            else:
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale)
