"""Fifth-order polynomial segments, the paper's equation (9).

A segment joins a start state (position, velocity, acceleration) at ``t0`` to an end state at
``t1``. Positions may be vectors of any length (joint vectors, plate positions): every component
gets its own polynomial ``p(t) = k5 s^5 + ... + k1 s + k0`` in the local time ``s = t - t0``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

_EXPONENTS = np.arange(6.0)
_SECOND_DERIVATIVE = np.array([2.0, 6.0, 12.0, 20.0])  # j (j - 1) for j = 2..5


def quintic_coefficients(
    duration: float, p0: Array, v0: Array, a0: Array, p1: Array, v1: Array, a1: Array
) -> Array:
    """Coefficients ``k`` (6, n) of eq. (9), ``k[j]`` multiplying ``s**j``, for boundary states
    (`quintic_coefficients_reference`; dense (n,) float states go through its compiled kernel,
    which gives the same bits).

    Args:
        duration: segment length T > 0, s.
        p0, v0, a0: (n,) start position, velocity, acceleration.
        p1, v1, a1: (n,) end position, velocity, acceleration.
    """
    states = (p0, v0, a0, p1, v1, a1)
    if not all(_dense_vector(x) for x in states) or len({len(x) for x in states}) != 1:
        return quintic_coefficients_reference(duration, *states)
    if not (np.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration: must be finite and > 0, got {duration}")
    from ballcatch import kernels

    T = float(duration)
    return kernels.quintic_coefficients(T, T**2, T**3, T**4, T**5, *states)


def quintic_coefficients_reference(
    duration: float, p0: Array, v0: Array, a0: Array, p1: Array, v1: Array, a1: Array
) -> Array:
    """`quintic_coefficients` in numpy, for any boundary states broadcasting to (n,)."""
    if not (np.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration: must be finite and > 0, got {duration}")
    p0, v0, a0, p1, v1, a1 = (_vector(x) for x in (p0, v0, a0, p1, v1, a1))
    T = duration
    T2 = T**2
    # The three low-order coefficients follow from the start state; the high-order ones solve
    # the end-state conditions (closed form of the 3x3 system).
    dp = p1 - (p0 + v0 * T + 0.5 * a0 * T2)
    dv = v1 - (v0 + a0 * T)
    da = a1 - a0
    k3 = (10.0 * dp - 4.0 * dv * T + 0.5 * da * T2) / T**3
    k4 = (-15.0 * dp + 7.0 * dv * T - da * T2) / T**4
    k5 = (6.0 * dp - 3.0 * dv * T + 0.5 * da * T2) / T**5
    return np.stack([p0, v0, 0.5 * a0, k3, k4, k5])


def _dense_vector(x: Array) -> bool:
    """Whether ``x`` is a 1-D float array the kernel takes as it is (C-contiguous, writeable)."""
    if not (type(x) is np.ndarray and x.ndim == 1 and x.dtype == np.float64):
        return False
    flags = x.flags
    return flags.c_contiguous and flags.writeable


def _vector(x: Array) -> Array:
    """``x`` as a 1-D float array (itself if it is one: the joint trajectories' rows are)."""
    if type(x) is np.ndarray and x.ndim == 1 and x.dtype == np.float64:
        return x
    return np.atleast_1d(np.asarray(x, dtype=float))


@dataclass(frozen=True)
class QuinticSegment:
    """One quintic segment on [t0, t1]; before t0 it holds the start, after t1 the end state.

    Attributes:
        t0, t1: start and end time, s.
        coefficients: (6, n), ``coefficients[j]`` multiplies ``(t - t0)**j``.
    """

    t0: float
    t1: float
    coefficients: Array

    @classmethod
    def between(
        cls,
        t0: float,
        t1: float,
        start: tuple[Array, Array, Array],
        end: tuple[Array, Array, Array],
    ) -> QuinticSegment:
        """Segment from ``start = (p, v, a)`` at t0 to ``end = (p, v, a)`` at t1."""
        return cls(float(t0), float(t1), quintic_coefficients(t1 - t0, *start, *end))

    @functools.cached_property
    def _compiled(self) -> bool:
        """Whether `kernels.quintic_state` takes the coefficients (dense (6, n) floats)."""
        k = self.coefficients
        return (
            type(k) is np.ndarray
            and k.dtype == np.float64
            and k.ndim == 2
            and k.shape[0] == 6
            and k.flags.c_contiguous
        )

    @property
    def dimension(self) -> int:
        return self.coefficients.shape[1]

    def evaluate(self, t: Array | float) -> tuple[Array, Array, Array]:
        """Position, velocity and acceleration at times ``t`` (shape (m,) or scalar).

        Returns arrays of shape (m, n) (or (n,) for a scalar t). Outside [t0, t1] the boundary
        state is continued at constant acceleration, so a segment that ends at rest holds its
        end position.
        """
        if isinstance(t, float) or np.ndim(t) == 0:  # (np.ndim of a float costs microseconds)
            return self._evaluate_scalar(float(t))
        t_arr = np.asarray(t, dtype=float)
        local = t_arr - self.t0
        s = np.clip(local, 0.0, self.t1 - self.t0)
        # rows of [1, s, ..., s^5] and their derivatives, times the coefficients
        powers = s[..., None] ** _EXPONENTS
        p = powers @ self.coefficients
        v = (powers[..., :5] * _EXPONENTS[1:]) @ self.coefficients[1:]
        a = (powers[..., :4] * _SECOND_DERIVATIVE) @ self.coefficients[2:]
        # beyond the ends: continue the boundary state at constant acceleration
        outside = (local - s)[..., None]
        if np.any(outside):
            p = p + v * outside + 0.5 * a * outside**2
            v = v + a * outside
        return p, v, a

    def _evaluate_scalar(self, t: float) -> tuple[Array, Array, Array]:
        """`evaluate` for one time: the controller's hot path (a few microseconds)."""
        local = t - self.t0
        s = min(max(local, 0.0), self.t1 - self.t0)
        outside = local - s
        state = _compiled_state() if not outside and self._compiled else None
        if state is not None:
            p, v, a = state(s, self.coefficients)
            return p, v, a
        return self._evaluate_basis(s, outside)

    def _evaluate_basis(self, s: float, outside: float) -> tuple[Array, Array, Array]:
        """`_evaluate_scalar` in numpy at the local time s (s) clamped to the segment and
        the time ``outside`` (s) it is beyond an end."""
        s2, s3 = s * s, s * s * s
        basis = np.array(
            [
                [1.0, s, s2, s3, s3 * s, s3 * s2],
                [0.0, 1.0, 2.0 * s, 3.0 * s2, 4.0 * s3, 5.0 * s3 * s],
                [0.0, 0.0, 2.0, 6.0 * s, 12.0 * s2, 20.0 * s3],
            ]
        )
        p, v, a = basis @ self.coefficients
        if outside:
            p = p + v * outside + 0.5 * a * outside**2
            v = v + a * outside
        return p, v, a


@functools.cache
def _compiled_state():
    """`kernels.quintic_state` if numpy's matmul of a (3, 6) basis and (6, n) coefficients
    gives its bits here (OpenBLAS's dgemm summing with fused multiply-adds from zero), checked
    once on random segments; else None (the numpy form stays)."""
    from ballcatch import kernels

    rng = np.random.default_rng(0)
    for _ in range(200):
        k = rng.normal(size=(6, 6)) * 10.0 ** rng.integers(-3, 3, size=(6, 1))
        segment = QuinticSegment(0.0, 1.0, k)
        s = float(rng.uniform(0.0, 1.0))
        want = np.array(segment._evaluate_basis(s, 0.0))
        if want.tobytes() != kernels.quintic_state(s, k).tobytes():
            return None
    return kernels.quintic_state
