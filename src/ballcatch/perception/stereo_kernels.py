"""Compiled (numba) arithmetic of the stereo match: the epipolar error of a pixel pair.

`ballcatch.perception.triangulation.epipolar_error_reference` computes it with numpy on (3,)
vectors, about 5 µs a frame pair of numpy's per-call costs for some 30 multiplications. The
kernel does the same arithmetic on scalars **in numpy's order**, so that the error (and the
measurement's quality made of it) keeps its bits: a matrix times a vector (OpenBLAS's dgemv) as
fma(a2, b2, fma(a0, b0, a1 b1)), a vector times a matrix or a vector plainly, left to right, as
in `ballcatch.control.plate_kernels` (`tests/perception/test_stereo.py` holds the kernel to the
numpy form, bit for bit where numpy sums this way). Compiled on first use and cached on disk.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ballcatch.fused import fma


@numba.njit(cache=True, error_model="numpy")  # x / 0 is inf or NaN, as in numpy
def epipolar_error(F: np.ndarray, u1: np.ndarray, u2: np.ndarray) -> float:
    """Mean distance (px) of the ideal pixel u2 (2,) from the epipolar line ``F x1`` of u1
    (2,) and of u1 from the line ``F^T x2`` of u2; F (3, 3), x = (u, v, 1)."""
    a, b, c, d = u1[0], u1[1], u2[0], u2[1]
    # line2 = F @ x1 (dgemv's fused order); its third term is not needed
    l20 = fma(F[0, 2], 1.0, fma(F[0, 0], a, F[0, 1] * b))
    l21 = fma(F[1, 2], 1.0, fma(F[1, 0], a, F[1, 1] * b))
    # line1 = F.T @ x2 = x2 @ F, left to right; the residual x2 @ F @ x1 = line1 @ x1
    l10 = c * F[0, 0] + d * F[1, 0] + 1.0 * F[2, 0]
    l11 = c * F[0, 1] + d * F[1, 1] + 1.0 * F[2, 1]
    l12 = c * F[0, 2] + d * F[1, 2] + 1.0 * F[2, 2]
    residual = abs(l10 * a + l11 * b + l12 * 1.0)
    return 0.5 * (residual / math.hypot(l20, l21) + residual / math.hypot(l10, l11))


@numba.njit(cache=True)
def fma_gemv3(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A @ x (3,) of a (3, 3) matrix in dgemv's fused order (the tests ask whether numpy sums
    this way on the machine)."""
    out = np.empty(3)
    for i in range(3):
        out[i] = fma(A[i, 2], x[2], fma(A[i, 0], x[0], A[i, 1] * x[1]))
    return out


_WARM = False


def warm_up() -> None:
    """Compile (or load from the disk cache) the kernels now, for the arrays a tracker passes
    (a rig's read-only fundamental matrix), so that the first frame does not pay for it."""
    global _WARM
    if _WARM:
        return
    F = np.eye(3)
    F.flags.writeable = False
    epipolar_error(F, np.zeros(2), np.zeros(2))
    _WARM = True
