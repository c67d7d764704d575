"""Compiled (numba) kernels of the drag EKF's update: the prediction over one measurement
interval and the Joseph-form correction (`ballcatch.estimation.ekf.DragEKF`).

numpy's per-call overhead on (3,) and (6, 6) arrays made most of an update's 40 µs. These
kernels do the arithmetic of the numpy forms (`predict_reference`, `correct_reference`) on
scalars, **in numpy's order**, so that the filter keeps its bits: a matrix product (OpenBLAS's
dgemm) sums with fused multiply-adds k = 0, 1, ... from zero; a dot product of 3-vectors
(ddot) and the gain times the innovation (dgemv on the Fortran-ordered gain) plainly, left to
right from zero (`tests/estimation/test_ekf_kernels.py` holds them to the numpy forms, bit for
bit where numpy sums this way). The linear solves stay with LAPACK (`DragEKF.update`).
Compiled on first use and cached on disk.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ballcatch.fused import fma


@numba.njit(cache=True)
def _matmul(A: np.ndarray, B: np.ndarray, transpose_b: bool) -> np.ndarray:
    """A @ B (or A @ B.T) of 2-D arrays, in dgemm's order (module docstring)."""
    m, depth = A.shape
    n = B.shape[0] if transpose_b else B.shape[1]
    out = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            acc = 0.0
            for k in range(depth):
                acc = fma(A[i, k], B[j, k] if transpose_b else B[k, j], acc)
            out[i, j] = acc
    return out


@numba.njit(cache=True)
def _norm3(v: np.ndarray) -> float:
    """|v| of a 3-vector as sqrt(v . v), ddot's order."""
    return math.sqrt(0.0 + v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


@numba.njit(cache=True)
def _accel(v: np.ndarray, g: np.ndarray, k: float) -> np.ndarray:
    """a = g - (k |v|) v (3,), m/s^2."""
    c = k * _norm3(v)
    return g - c * v


@numba.njit(cache=True)
def _rk4(x: np.ndarray, g: np.ndarray, k: float, dt: float) -> np.ndarray:
    """The state x (n,) one RK4 step of dt (s) on: (p, v) flown, the rest as it was."""
    p, v = x[:3], x[3:6]
    half = 0.5 * dt
    k1v = _accel(v, g, k)
    k2p = v + half * k1v
    k2v = _accel(k2p, g, k)
    k3p = v + half * k2v
    k3v = _accel(k3p, g, k)
    k4p = v + dt * k3v
    k4v = _accel(k4p, g, k)
    sixth = dt / 6
    out = x.copy()
    out[:3] = p + sixth * (v + 2.0 * k2p + 2.0 * k3p + k4p)
    out[3:6] = v + sixth * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return out


@numba.njit(cache=True)
def _jacobian(speed_v: np.ndarray, k: float, n: int) -> np.ndarray:
    """d (p', v', k') / d x (n, n) at the step's mean velocity speed_v (3,): the identity block
    of p', the drag block -k (|v| I + v v^T / |v|) and, with n = 7, k's column -|v| v."""
    A = np.zeros((n, n))
    for i in range(3):
        A[i, 3 + i] = 1.0
    speed = _norm3(speed_v)
    if speed > 0:
        for i in range(3):
            for j in range(3):
                eye = 1.0 if i == j else 0.0
                A[3 + i, 3 + j] = -k * (speed * eye + speed_v[i] * speed_v[j] / speed)
    if n == 7:
        for i in range(3):
            A[3 + i, 6] = -speed * speed_v[i]
    return A


@numba.njit(cache=True)
def predict(
    x: np.ndarray,
    P: np.ndarray,
    g: np.ndarray,
    k: float,
    dt: float,
    noise: tuple[float, float, float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """`predict_reference` (its docstring) on new arrays: the state x (n,) and covariance
    P (n, n) dt (s) on, n = 6 or 7 (k in the state)."""
    n = x.shape[0]
    x_new = _rk4(x, g, k, dt)
    A = _jacobian(0.5 * (x[3:6] + x_new[3:6]), k, n)
    Ah = A * dt
    AhAh = _matmul(Ah, Ah, False)
    Phi = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            Phi[i, j] = ((1.0 if i == j else 0.0) + Ah[i, j]) + AhAh[i, j] / 2
    Q = np.zeros((n, n))
    pp, pv, vv, walk = noise
    for i in range(3):
        Q[i, i], Q[i, i + 3], Q[i + 3, i], Q[i + 3, i + 3] = pp, pv, pv, vv
    P_new = _matmul(_matmul(Phi, P, False), Phi, True) + Q
    if n == 7:
        P_new[6, 6] += walk
    return x_new, P_new


@numba.njit(cache=True)
def correct(
    x: np.ndarray, P: np.ndarray, G: np.ndarray, innovation: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """`correct_reference` (its docstring) on new arrays: x (n,) and P (n, n) corrected by the
    innovation (3,) with the gain K = G^T, G = S^-1 P[:3, :] (3, n), R (3, 3)."""
    n = x.shape[0]
    K = G.T
    x_new = np.empty(n)
    for i in range(n):
        x_new[i] = x[i] + (0.0 + K[i, 0] * innovation[0] + K[i, 1] * innovation[1]
                           + K[i, 2] * innovation[2])  # fmt: skip
    I_KH = np.zeros((n, n))
    for i in range(n):
        I_KH[i, i] = 1.0
        for j in range(3):
            I_KH[i, j] = I_KH[i, j] - K[i, j]
    joseph = _matmul(_matmul(I_KH, P, False), I_KH, True)
    noise = _matmul(_matmul(K, R, False), K, True)
    return x_new, joseph + noise


_WARM = False


def warm_up() -> None:
    """Compile (or load from the disk cache) the kernels now, for the 6- and 7-state filters,
    so that the first update after the throw's trigger does not pay for it."""
    global _WARM
    if _WARM:
        return
    g = np.array([0.0, 0.0, -9.81])
    for n in (6, 7):
        x, P = np.ones(n), np.eye(n)
        x, P = predict(x, P, g, 0.02, 0.01, (0.0, 0.0, 0.0, 0.0))
        correct(x, P, np.ascontiguousarray(P[:3, :]), np.ones(3), np.eye(3))
    _WARM = True
