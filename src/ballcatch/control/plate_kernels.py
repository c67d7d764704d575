"""Compiled (numba) kernels of the balancing loop: the plate filter's Kalman step, the joint
speed test of the balanced reference and the joint bounds it holds.

`PlateBallFilter` (`plate_estimator`) runs a 3-state Kalman filter per plate axis every control
period, and again for every period a delayed camera measurement replays: numpy's per-call
overhead on (3,) and (3, 3) arrays cost about 30 µs a period. These kernels do the same
arithmetic on scalars, **in numpy's order**, so that the filter's results keep their bits: a
(3, 3) matrix product (OpenBLAS's dgemm) sums with fused multiply-adds k = 0, 1, 2 from zero; a
matrix times a vector (dgemv) as fma(a2, b2, fma(a0, b0, a1 b1)); a vector times a matrix or a
vector plainly, left to right (`tests/control/test_plate_kernels.py` holds them to the numpy
filter, bit for bit where numpy sums this way). Compiled on first use and cached on disk.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic


@intrinsic
def fma(typingctx, a, b, c):
    """a b + c rounded once (LLVM's fused multiply-add), as BLAS's kernels compute it."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@numba.njit(cache=True)
def _matmul3(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """out = A @ B of (3, 3) matrices, in dgemm's order (module docstring)."""
    for i in range(3):
        for j in range(3):
            acc = fma(A[i, 0], B[0, j], 0.0)
            acc = fma(A[i, 1], B[1, j], acc)
            out[i, j] = fma(A[i, 2], B[2, j], acc)


@numba.njit(cache=True)
def _matmul3_t(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """out = A @ B.T of (3, 3) matrices, in dgemm's order."""
    for i in range(3):
        for j in range(3):
            acc = fma(A[i, 0], B[j, 0], 0.0)
            acc = fma(A[i, 1], B[j, 1], acc)
            out[i, j] = fma(A[i, 2], B[j, 2], acc)


@numba.njit(cache=True)
def _predict(x: np.ndarray, P: np.ndarray, dt: float, accel: np.ndarray, q: tuple) -> None:
    """In place, both axes: x (2, 3) <- x F^T + accel G^T, P (2, 3, 3) <- F P F^T + Q for the
    state (p, v, b), F = [[1, dt, 0], [0, 1, 0], [0, 0, 1]], G = (dt^2 / 2, dt, 0); accel (2,)
    m/s^2, q = (Q_pp, Q_pv, Q_vv, Q_bb) the process noise of the period."""
    F = np.zeros((3, 3))
    F[0, 0], F[0, 1], F[1, 1], F[2, 2] = 1.0, dt, 1.0, 1.0
    G = (0.5 * dt * dt, dt, 0.0)
    Q = np.zeros((3, 3))
    Q[0, 0], Q[0, 1], Q[1, 0], Q[1, 1], Q[2, 2] = q[0], q[1], q[1], q[2], q[3]
    FP = np.empty((3, 3))
    FPF = np.empty((3, 3))
    for a in range(2):
        x0, x1, x2 = x[a, 0], x[a, 1], x[a, 2]
        for i in range(3):
            acc = fma(x0, F[i, 0], 0.0)
            acc = fma(x1, F[i, 1], acc)
            x[a, i] = fma(x2, F[i, 2], acc) + accel[a] * G[i]
        _matmul3(F, P[a], FP)
        _matmul3_t(FP, F, FPF)
        for i in range(3):
            for j in range(3):
                P[a, i, j] = FPF[i, j] + Q[i, j]


@numba.njit(cache=True)
def _update(x: np.ndarray, P: np.ndarray, axis: int, H: tuple, z: float, variance: float) -> None:
    """In place: fuse the scalar measurement z = H (p, v, b) with ``variance`` into one axis
    of x (2, 3), P (2, 3, 3), the covariance in Joseph form."""
    Pa = P[axis]
    H0, H1, H2 = H
    HP = np.empty(3)
    for j in range(3):
        HP[j] = H0 * Pa[0, j] + H1 * Pa[1, j] + H2 * Pa[2, j]
    S = (HP[0] * H0 + HP[1] * H1 + HP[2] * H2) + variance
    K = np.empty(3)
    for i in range(3):
        K[i] = fma(Pa[i, 2], H2, fma(Pa[i, 0], H0, Pa[i, 1] * H1)) / S
    innovation = z - (H0 * x[axis, 0] + H1 * x[axis, 1] + H2 * x[axis, 2])
    for i in range(3):
        x[axis, i] = x[axis, i] + K[i] * innovation
    I_KH = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            I_KH[i, j] = (1.0 if i == j else 0.0) - K[i] * H[j]
    IP = np.empty((3, 3))
    IPI = np.empty((3, 3))
    _matmul3(I_KH, Pa, IP)
    _matmul3_t(IP, I_KH, IPI)
    for i in range(3):
        for j in range(3):
            P[axis, i, j] = IPI[i, j] + variance * (K[i] * K[j])


@numba.njit(cache=True)
def kalman_step(
    x: np.ndarray,
    P: np.ndarray,
    dt: float,
    accel: np.ndarray,
    q: tuple,
    H: tuple,
    z: np.ndarray,
    variance: np.ndarray,
    fuse: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """One period of the plate filter (`plate_estimator.PlateBallFilter`) on new arrays (the
    inputs are left as they are): predict the state x (2, 3) (per axis p, v, b) and its
    covariance P (2, 3, 3) by dt (s; none if dt <= 0) with the input acceleration accel (2,)
    m/s^2 and the period's process noise q = (Q_pp, Q_pv, Q_vv, Q_bb); then, if ``fuse``,
    fuse the measurement z (2,) = H (p, v, b) per axis with its variance (2,) (Joseph form).
    The arithmetic of `plate_estimator.predict_reference` and `update_reference`, in numpy's
    order (module docstring)."""
    x, P = x.copy(), P.copy()
    if dt > 0.0:
        _predict(x, P, dt, accel, q)
    if fuse:
        for axis in range(2):
            _update(x, P, axis, H, z[axis], variance[axis])
    return x, P


@numba.njit(cache=True)
def _maximum(a: float, b: float) -> float:
    """np.maximum of two floats (a NaN in either gives NaN)."""
    return a if (a >= b or a != a) else b


@numba.njit(cache=True)
def _minimum(a: float, b: float) -> float:
    """np.minimum of two floats (a NaN in either gives NaN)."""
    return a if (a <= b or a != a) else b


@numba.njit(cache=True)
def range_bounds(limits: np.ndarray, margin: float, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`plate_balancer.range_bounds` for the joint limits (n, 2) rad, the margin (rad) and
    q (n,): each range less the margin at both ends, never tighter than q, never past the
    ends; the same operations joint by joint as its numpy form."""
    n = q.shape[0]
    low, high = np.empty(n), np.empty(n)
    for i in range(n):
        lo, hi = limits[i, 0], limits[i, 1]
        low[i] = _minimum(_maximum(_minimum(lo + margin, q[i]), lo), hi)
        high[i] = _minimum(_maximum(_maximum(hi - margin, q[i]), lo), hi)
    return low, high


@numba.njit(cache=True, error_model="numpy")
def beyond_limits(
    dq: np.ndarray,
    dq_prev: np.ndarray,
    dt: float,
    q_d: np.ndarray,
    qd_d: np.ndarray,
    hold_low: np.ndarray,
    hold_high: np.ndarray,
    brake: np.ndarray,
    speed_bound: np.ndarray,
) -> bool:
    """Whether a joint of the balanced reference would be too fast this period: the test of
    `plate_balancer.PlateBalancer._within_limits` (its docstring; all (n_joints,), rad, rad/s,
    rad/s^2, dt s), joint by joint with the same operations as its numpy form."""
    for i in range(dq.shape[0]):
        rate = (dq[i] - dq_prev[i]) / dt
        wanted = qd_d[i] + rate
        q_ref = q_d[i] + dq_prev[i]
        up = np.sqrt(2.0 * brake[i] * _maximum(hold_high[i] - q_ref, 0.0))
        down = np.sqrt(2.0 * brake[i] * _maximum(q_ref - hold_low[i], 0.0))
        upper = _maximum(_minimum(speed_bound[i], up), qd_d[i])
        lower = _minimum(_maximum(-speed_bound[i], -down), qd_d[i])
        if wanted > upper or wanted < lower:
            return True
    return False


def warm_up() -> None:
    """Compile (or load from the disk cache) the kernels now, with the argument types the
    filter passes, so that the first catch does not pay for it."""
    x, P, two = np.zeros((2, 3)), np.zeros((2, 3, 3)), np.ones(2)
    kalman_step(x, P, 0.001, two, (0.0,) * 4, (1.0, 0.0, 1.0), two, two, True)
    six = np.ones(6)
    beyond_limits(six, six, 0.001, six, six, six, six, six, six)
    range_bounds(np.ones((6, 2)), 0.01, six)
