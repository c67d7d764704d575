"""Compiled (numba) kernels of the balancing loop: the plate filter's Kalman step, the joint
speed test of the balanced reference and the joint bounds it holds, the joint offsets of a
balancing step (`joint_offsets`).

`PlateBallFilter` (`plate_estimator`) runs a 3-state Kalman filter per plate axis every control
period, and again for every period a delayed camera measurement replays: numpy's per-call
overhead on (3,) and (3, 3) arrays cost about 30 µs a period. These kernels do the same
arithmetic on scalars, **in numpy's order**, so that the filter's results keep their bits: a
(3, 3) matrix product (OpenBLAS's dgemm) sums with fused multiply-adds k = 0, 1, 2 from zero; a
matrix times a vector (dgemv) as fma(a2, b2, fma(a0, b0, a1 b1)); a vector times a matrix or a
vector plainly, left to right (`tests/control/test_plate_kernels.py` holds them to the numpy
filter, bit for bit where numpy sums this way). Compiled on first use and cached on disk.

The later kernels do not reproduce an order: they call **the BLAS routine numpy calls**, in
numpy's own OpenBLAS, with the arguments numpy's ``matmul`` passes for these shapes and
layouts (C-contiguous operands, their transposes), and LAPACK's least squares (dgelsd) in
scipy's, as ``scipy.linalg.lapack`` does: the bits are numpy's and scipy's by construction.
Where numpy's OpenBLAS cannot be found (another numpy build), `HAVE_BLAS` is False and the
callers keep their numpy forms.
"""

from __future__ import annotations

import ctypes
import glob
import os

import numba
import numpy as np
from llvmlite import binding
from numba import types
from numba.extending import get_cython_function_address

from ballcatch import kernels
from ballcatch.fused import fma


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


# ---- numpy's BLAS and scipy's LAPACK, called from kernels --------------------------------------
_GEMV, _GEMM, _DGELSD = "scipy_cblas_dgemv64_", "scipy_cblas_dgemm64_", "ballcatch_scipy_dgelsd"
_ROW_MAJOR, _COL_MAJOR, _NO_TRANS, _TRANS = 101, 102, 111, 112  # (cblas.h's enums)


def _bind_libraries() -> bool:
    """Make numpy's OpenBLAS (its ILP64 cblas_dgemv and cblas_dgemm) and scipy's dgelsd known
    to the kernels' linker by name; False where numpy's OpenBLAS is not the wheel's bundled
    one (`HAVE_BLAS`)."""
    numpy_libs = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
    found = glob.glob(os.path.join(numpy_libs, "libscipy_openblas64_*.so"))
    blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
    ilp64 = "USE64BITINT" in blas.get("openblas configuration", "")
    if len(found) != 1 or blas.get("name") != "scipy-openblas" or not ilp64:
        return False
    try:
        openblas = ctypes.CDLL(found[0])  # (the library numpy has loaded already)
        for name in (_GEMV, _GEMM):
            binding.add_symbol(name, ctypes.cast(getattr(openblas, name), ctypes.c_void_p).value)
        binding.add_symbol(
            _DGELSD, get_cython_function_address("scipy.linalg.cython_lapack", "dgelsd")
        )
    except (OSError, AttributeError, ValueError):
        return False
    return True


HAVE_BLAS = _bind_libraries()

_f64, _i32, _i64 = types.float64, types.int32, types.int64
_dp, _ip = types.CPointer(types.float64), types.CPointer(types.int32)
_cblas_dgemv = types.ExternalFunction(
    _GEMV, types.void(_i32, _i32, _i64, _i64, _f64, _dp, _i64, _dp, _i64, _f64, _dp, _i64)
)
_cblas_dgemm = types.ExternalFunction(
    _GEMM,
    types.void(_i32, _i32, _i32, _i64, _i64, _i64, _f64, _dp, _i64, _dp, _i64, _f64, _dp, _i64),
)
_lapack_dgelsd = types.ExternalFunction(
    _DGELSD,
    types.void(_ip, _ip, _ip, _dp, _ip, _dp, _ip, _dp, _dp, _ip, _dp, _ip, _ip, _ip),
)


@numba.njit(cache=True)
def _blas_layout(A: np.ndarray) -> None:
    """Raise unless A's rows are contiguous (row stride >= row length): the layouts for which
    numpy calls BLAS as these kernels do."""
    if A.strides[1] != 8 or A.strides[0] < 8 * A.shape[1] or A.strides[0] % 8 != 0:
        raise ValueError("BLAS kernels: the matrix's rows must be contiguous")


@numba.njit(cache=True)
def _step(v: np.ndarray) -> int:
    """A vector's step in elements (BLAS's inc), raising unless it is positive."""
    if v.strides[0] < 8 or v.strides[0] % 8 != 0:
        raise ValueError("BLAS kernels: a vector's step must be positive")
    return v.strides[0] // 8


@numba.njit(cache=True)
def matvec(A: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
    """y (m,) = A @ x for A (m, n) with contiguous rows (row stride >= n), x (n,): numpy's
    call (cblas_dgemv, column-major, transposed)."""
    _blas_layout(A)
    m, n = A.shape
    lda, incx, incy = A.strides[0] // 8, _step(x), _step(y)
    _cblas_dgemv(
        _COL_MAJOR, _TRANS, n, m, 1.0, A.ctypes, lda, x.ctypes, incx, 0.0, y.ctypes, incy
    )  # fmt: skip


@numba.njit(cache=True)
def matvec_t(A: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
    """y (n,) = A.T @ x for A (m, n) with contiguous rows, x (m,): numpy's call for the
    transposed view (cblas_dgemv, row-major, transposed)."""
    _blas_layout(A)
    m, n = A.shape
    lda, incx, incy = A.strides[0] // 8, _step(x), _step(y)
    _cblas_dgemv(
        _ROW_MAJOR, _TRANS, m, n, 1.0, A.ctypes, lda, x.ctypes, incx, 0.0, y.ctypes, incy
    )  # fmt: skip


@numba.njit(cache=True)
def matmul_tn(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """out (n, p) = A.T @ B for A (k, n), B (k, p) with contiguous rows, out C-contiguous:
    numpy's call (cblas_dgemm, row-major, the first operand transposed)."""
    _blas_layout(A)
    _blas_layout(B)
    _blas_layout(out)
    k, n = A.shape
    p = B.shape[1]
    lda, ldb, ldc = A.strides[0] // 8, B.strides[0] // 8, out.strides[0] // 8
    _cblas_dgemm(
        _ROW_MAJOR, _TRANS, _NO_TRANS, n, p, k, 1.0, A.ctypes, lda, B.ctypes, ldb, 0.0,
        out.ctypes, ldc,
    )  # fmt: skip


@numba.njit(cache=True)
def matmul_nt(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """out (m, n) = A @ B.T for A (m, k), B (n, k) with contiguous rows, out C-contiguous:
    numpy's call (cblas_dgemm, row-major, the second operand transposed)."""
    _blas_layout(A)
    _blas_layout(B)
    _blas_layout(out)
    m, k = A.shape
    n = B.shape[0]
    lda, ldb, ldc = A.strides[0] // 8, B.strides[0] // 8, out.strides[0] // 8
    _cblas_dgemm(
        _ROW_MAJOR, _NO_TRANS, _TRANS, m, n, k, 1.0, A.ctypes, lda, B.ctypes, ldb, 0.0,
        out.ctypes, ldc,
    )  # fmt: skip


@numba.njit(cache=True)
def dgelsd(A: np.ndarray, b: np.ndarray, rcond: float, lwork: int, liwork: int) -> tuple:
    """LAPACK's least-norm least squares of A (m, n) x = b (m,), as
    ``scipy.linalg.lapack.dgelsd(A, b padded to max(m, n), lwork, liwork, rcond)`` calls it
    (A copied to column-major order): (x (n,), rank, info)."""
    m, n = A.shape
    a = np.asfortranarray(A)
    rhs = np.zeros(max(m, n))
    rhs[:m] = b
    ints = np.array([m, n, 1, m, max(m, n), lwork, 0, 0], dtype=np.int32)  # ... rank, info
    s, work = np.empty(min(m, n)), np.empty(max(1, lwork))
    iwork = np.empty(max(1, liwork), dtype=np.int32)
    cond = np.array([rcond])
    _lapack_dgelsd(
        ints.ctypes, ints[1:].ctypes, ints[2:].ctypes, a.ctypes, ints[3:].ctypes, rhs.ctypes,
        ints[4:].ctypes, s.ctypes, cond.ctypes, ints[6:].ctypes, work.ctypes, ints[5:].ctypes,
        iwork.ctypes, ints[7:].ctypes,
    )  # fmt: skip
    return rhs[:n].copy(), ints[6], ints[7]


@numba.njit(cache=True)
def balancing_twist(R: np.ndarray, tilt: np.ndarray, shift: np.ndarray, h: float) -> np.ndarray:
    """The plate's displacement (6,) (linear m, rotation rad, world axes) for the tilt phi (2,)
    rad about the pivot h (m) above the plate centre and the shift (2,) m along the plate,
    the plate's rotation R (3, 3): `plate_balancer.balancing_twist_reference`'s operations."""
    d0, d1, d2 = -tilt[1], tilt[0], 0.0  # the plate's rotation (x, y, z), plate frame
    # the centre turned about the pivot: delta x (0, 0, -h), as `plate_ball.cross_floats`
    t0, t1, t2 = d1 * -h - d2 * 0.0, d2 * 0.0 - d0 * -h, d0 * 0.0 - d1 * 0.0
    twist = np.empty(6)
    matvec(R, np.array([shift[0] + t0, shift[1] + t1, 0.0 + t2]), twist[:3])
    matvec(R, np.array([d0, d1, d2]), twist[3:])
    return twist


@numba.njit(cache=True)
def joint_offsets(
    J: np.ndarray,
    R: np.ndarray,
    balancing: tuple[np.ndarray, np.ndarray, float],
    q: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    lwork: int,
    liwork: int,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """The plate's displacement (6,) for ``balancing`` = (tilt (2,) rad, shift (2,) m, pivot
    height m) (`balancing_twist`) and the first pass of `plate_balancer.balancing_joints` for
    it, the Jacobian J (6, n), the plate's rotation R (3, 3), the joint angles q (n,) and the
    bounds low, high (n,) (rad): the least-norm offsets (n,) of the five conditions (dgelsd,
    rcond 1e-9; the workspace sizes lwork, liwork), and whether they stand: False where the
    five conditions have rank < 5 or a joint would leave its bounds (then the caller takes
    the general path with the displacement)."""
    twist = balancing_twist(R, balancing[0], balancing[1], balancing[2])
    n = J.shape[1]
    A = np.empty((5, n))
    A[:3] = J[:3]
    matmul_tn(R[:, :2], J[3:], A[3:])  # the two tilts: R[:, :2].T @ J[3:]
    b = np.empty(5)
    b[:3] = twist[:3]
    matvec_t(R[:, :2], twist[3:], b[3:])
    dq, rank, info = dgelsd(A, b, 1e-9, lwork, liwork)
    if rank < 5 or info != 0:
        return twist, dq, False
    for i in range(n):
        moved = q[i] + dq[i]
        target = _minimum(_maximum(moved, low[i]), high[i])
        if target != moved:
            return twist, dq, False
        dq[i] = target - q[i]
    return twist, dq, True


@numba.njit(cache=True)
def balancing_step(
    J: np.ndarray,
    R: np.ndarray,
    tilt: np.ndarray,
    shift: np.ndarray,
    h: float,
    q_d: np.ndarray,
    qd_d: np.ndarray,
    limits: np.ndarray,
    margin: float,
    lwork: int,
    liwork: int,
    dq_prev: np.ndarray,
    dt: float,
    brake: np.ndarray,
    speed_bound: np.ndarray,
) -> tuple:
    """The joint offsets' period in one call: the bounds (`range_bounds` of the plan's q_d
    (n,) for the joint ``limits`` (n, 2) rad less ``margin``), `joint_offsets` within them
    (J, R, tilt, shift, h as there; the dgelsd workspace sizes lwork, liwork) and, where
    those stand, the speed test `beyond_limits` (the plan's speeds qd_d (n,), the last
    offsets dq_prev (n,), dt s, the braking decelerations and speed bounds (n,)): (twist
    (6,), dq (n,), whether dq stands, low, high (n,), whether a joint would be too fast
    (False where dq does not stand: not tested)). Arguments flat: a tuple costs numba's
    dispatch more than its arrays."""
    low, high = range_bounds(limits, margin, q_d)
    twist, dq, done = joint_offsets(J, R, (tilt, shift, h), q_d, low, high, lwork, liwork)
    beyond = False
    if done:
        beyond = beyond_limits(dq, dq_prev, dt, q_d, qd_d, low, high, brake, speed_bound)
    return twist, dq, done, low, high, beyond


@numba.njit(cache=True)
def _cross(a: tuple, b: tuple) -> tuple:
    """a x b of float triples (`plate_ball.cross_floats`'s arithmetic)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@numba.njit(cache=True)
def plate_frame(
    R: np.ndarray, gravity: np.ndarray, accel: np.ndarray, twist: np.ndarray
) -> np.ndarray:
    """Rows (4, 3), plate (sensor) frame: gravity, the plate's linear acceleration, its angular
    acceleration and angular velocity, from R (3, 3), gravity (3,) and the plate's
    acceleration and twist (6,) (linear, angular) in world axes: R.T @ each, numpy's call."""
    out = np.empty((4, 3))
    matvec_t(R, gravity, out[0])
    matvec_t(R, accel[:3], out[1])
    matvec_t(R, accel[3:], out[2])
    matvec_t(R, twist[3:], out[3])
    return out


@numba.njit(cache=True)
def ft_contact(
    frame: np.ndarray,
    force: np.ndarray,
    torque: np.ndarray,
    mass: float,
    com: np.ndarray,
    inertia: np.ndarray,
    h: float,
) -> tuple[float, float, float]:
    """`balancing.ball_on_plate` for the `plate_frame` rows (4, 3) and the reading (force,
    torque (3,) N, N m): the ball's contact point (x, y) m on the plate and its pressing force
    (N); the plate's mass (kg), centre of mass (3,) m, inertia (3, 3) kg m^2 (rows
    contiguous) and surface height h (m) in the sensor frame. The operations of
    `balancing.ball_wrench` and `balancing.contact_point`, element by element."""
    g, a, alpha, w = frame[0], frame[1], frame[2], frame[3]
    specific = (g[0] - a[0], g[1] - a[1], g[2] - a[2])
    arm = _cross((com[0], com[1], com[2]), specific)
    I_alpha, I_w = np.empty(3), np.empty(3)
    matvec(inertia, alpha, I_alpha)
    matvec(inertia, w, I_w)
    gyro = _cross((w[0], w[1], w[2]), (I_w[0], I_w[1], I_w[2]))
    F = np.empty(3)
    M = np.empty(3)
    for i in range(3):
        F[i] = -mass * specific[i] - force[i]
        M[i] = ((-torque[i] - mass * arm[i]) + I_alpha[i]) + gyro[i]
    pressing = -F[2]
    if pressing <= 1e-9:
        return 0.0, 0.0, pressing
    return (h * F[0] - M[1]) / F[2], (M[0] + h * F[1]) / F[2], pressing


@numba.njit(cache=True)
def poses_and_jacobians(
    g: np.ndarray, q: np.ndarray, q_d: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plate's poses and Jacobians at the encoders' angles q (6,) and the plan's q_d (6,)
    in one call: positions (2, 3) m, rotations (2, 3, 3), Jacobians (2, 6, 6), row 0 for q,
    row 1 for q_d; ``g`` is `ArmGeometry.vector`. The compiled `ballcatch.kernels.fk` and
    `ballcatch.kernels.jacobian` of the batch (q, q_d) themselves, so the bits are those of
    ``robot.fk`` and ``robot.jacobian``."""
    Q = np.empty((2, 6))
    for i in range(6):
        Q[0, i], Q[1, i] = q[i], q_d[i]
    P, R = kernels.fk(g, Q)
    return P, R, kernels.jacobian(g, Q)


@numba.njit(cache=True)
def encoder_twist(
    J: np.ndarray, qd: np.ndarray, previous: np.ndarray, valid: bool, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """The plate's twist J @ qd (6,) (m/s, rad/s, world axes) for the Jacobian J (6, 6) at
    the encoders' q and their speeds qd (6,), and its acceleration (6,) over the period dt
    (s) since ``previous`` (zero unless ``valid``): numpy's product, then element-wise."""
    twist = np.empty(6)
    matvec(J, qd, twist)
    accel = np.zeros(6)
    if valid:
        for i in range(6):
            accel[i] = (twist[i] - previous[i]) / dt
    return twist, accel


@numba.njit(cache=True)
def plan_motion(
    J_ref: np.ndarray,
    R_ref: np.ndarray,
    R_meas: np.ndarray,
    qd_d: np.ndarray,
    plan_velocity: np.ndarray,
    twist: np.ndarray,
    gravity: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What `plate_balancer.PlateBalancer.offsets` needs of the plan's motion: the plan's
    plate velocity (3,) (J_ref @ qd_d, m/s), its specific force in the plan's plate frame (3,)
    (m/s^2; its acceleration differenced since ``plan_velocity`` over dt s), and the
    balancing tilt the plate has (encoders: R_meas (3, 3), twist (6,)) relative to the plan's
    orientation R_ref, and its rate: rows (2, 2) (phi (rad), phi' (rad/s)). The operations of
    `plate_balancer.plan_motion_reference`."""
    plan_twist = np.empty(6)
    matvec(J_ref, qd_d, plan_twist)
    velocity = plan_twist[:3].copy()
    relative = np.empty(3)
    for i in range(3):
        relative[i] = gravity[i] - (velocity[i] - plan_velocity[i]) / dt
    f_ref = np.empty(3)
    matvec_t(R_ref, relative, f_ref)
    R_rel = np.empty((3, 3))
    matmul_tn(R_ref, R_meas, R_rel)
    d_x = 0.5 * (R_rel[2, 1] - R_rel[1, 2])
    d_y = 0.5 * (R_rel[0, 2] - R_rel[2, 0])
    w_meas, w_plan = np.empty(3), np.empty(3)
    matvec_t(R_ref, twist[3:], w_meas)
    matvec_t(R_ref, plan_twist[3:], w_plan)
    w_rel_x, w_rel_y = w_meas[0] - w_plan[0], w_meas[1] - w_plan[1]
    measured = np.empty((2, 2))
    measured[0, 0], measured[0, 1] = d_y, -d_x
    measured[1, 0], measured[1, 1] = w_rel_y, -w_rel_x
    return velocity, f_ref, measured


@numba.njit(cache=True)
def encoders_and_plan(
    g: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    q_d: np.ndarray,
    qd_d: np.ndarray,
    previous: np.ndarray,
    valid: bool,
    plan_velocity: np.ndarray,
    gravity: np.ndarray,
    dt: float,
) -> tuple:
    """The plate's motion of one balancing period in one call: `poses_and_jacobians` at the
    encoders' angles q (6,) and the plan's q_d (6,), the encoders' twist and acceleration for
    their speeds qd (6,) (`encoder_twist`, since the ``previous`` twist (6,) if ``valid``),
    and `plan_motion` for the plan's speeds qd_d (6,) and its last plate velocity
    ``plan_velocity`` (3,): (P (2, 3), R (2, 3, 3), J (2, 6, 6), twist (6,), acceleration
    (6,), the plan's plate velocity (3,), its specific force (3,), the measured tilt and rate
    rows (2, 2)), the operations of those kernels (arguments flat: a tuple costs numba's
    dispatch more than its arrays)."""
    P, R, J = poses_and_jacobians(g, q, q_d)
    twist, accel = encoder_twist(J[0], qd, previous, valid, dt)
    plan = plan_motion(J[1], R[1], R[0], qd_d, plan_velocity, twist, gravity, dt)
    velocity, f_ref, measured = plan
    return P, R, J, twist, accel, velocity, f_ref, measured


@numba.njit(cache=True)
def ball_acceleration(
    rolling: float, radius: float, rolling_friction: float, state: np.ndarray, frame: np.ndarray
) -> tuple[float, float]:
    """`plate_ball.PlateBallModel.acceleration` (m/s^2, along the plate x, y) of the ball with
    the rolling factor k, radius (m) and rolling friction (m) for the filter's state (2, 3)
    (per axis position m, velocity m/s, bias) and the `plate_frame` rows (4, 3) (gravity,
    the plate's acceleration, angular acceleration, angular velocity): the same operations."""
    k, rb = rolling, radius
    g, a, al, w = frame[0], frame[1], frame[2], frame[3]
    f = (g[0] - a[0], g[1] - a[1], g[2] - a[2])
    al3, w3 = (al[0], al[1], al[2]), (w[0], w[1], w[2])
    vx, vy = state[0, 1], state[1, 1]
    r, v = (state[0, 0], state[1, 0], rb), (vx, vy, 0.0)
    turn, spin, coriolis = _cross(al3, r), _cross(w3, _cross(w3, r)), _cross(w3, v)
    rot0 = -turn[0] - spin[0] - 2.0 * coriolis[0]
    rot1 = -turn[1] - spin[1] - 2.0 * coriolis[1]
    rot2 = -turn[2] - spin[2] - 2.0 * coriolis[2]
    tilting = rb * (1.0 - k)
    a_x = k * (f[0] + rot0) + tilting * -al3[1]
    a_y = k * (f[1] + rot1) + tilting * al3[0]
    speed = np.hypot(vx, vy)
    pressing = -(f[2] + rot2)
    if rolling_friction > 0.0 and speed > 1e-6 and pressing > 0.0:
        drag = k * rolling_friction * pressing / rb
        a_x -= drag * vx / speed
        a_y -= drag * vy / speed
    return a_x, a_y


@numba.njit(cache=True)
def ft_std(frame: np.ndarray, position_std: float, alpha_std: float) -> float:
    """The std (m) of an F/T contact point, hypot(position_std, alpha_std |alpha|), for the
    plate's angular acceleration alpha (row 2 of the `plate_frame` rows (4, 3), rad/s^2):
    `plate_balancer.ft_std_reference`'s operations."""
    a_x, a_y, a_z = frame[2, 0], frame[2, 1], frame[2, 2]
    return np.hypot(position_std, alpha_std * np.sqrt(a_x * a_x + a_y * a_y + a_z * a_z))


@numba.njit(cache=True)
def ft_reading(
    R: np.ndarray,
    gravity: np.ndarray,
    accel: np.ndarray,
    twist: np.ndarray,
    force: np.ndarray,
    torque: np.ndarray,
    mass: float,
    com: np.ndarray,
    inertia: np.ndarray,
    h: float,
) -> tuple[np.ndarray, float, float, float]:
    """`plate_frame` and `ft_contact` in one call (their arguments): the frame's rows (4, 3)
    and the contact point (x, y) m with the pressing force (N)."""
    frame = plate_frame(R, gravity, accel, twist)
    x, y, pressing = ft_contact(frame, force, torque, mass, com, inertia, h)
    return frame, x, y, pressing


@numba.njit(cache=True)
def filter_input(
    model: tuple[float, float, float],
    state: np.ndarray,
    frame: np.ndarray,
    position_std: float,
    alpha_std: float,
) -> tuple[float, float, float]:
    """`ball_acceleration` (``model`` = its rolling factor, radius m, rolling friction m) and
    `ft_std` in one call: the filter's input (a_x, a_y) m/s^2 and the F/T reading's std m."""
    a_x, a_y = ball_acceleration(model[0], model[1], model[2], state, frame)
    return a_x, a_y, ft_std(frame, position_std, alpha_std)


@numba.njit(cache=True)
def lqr_state(
    position: np.ndarray,
    velocity: np.ndarray,
    phi: np.ndarray,
    phi_rate: np.ndarray,
    shift: np.ndarray,
    shift_rate: np.ndarray,
    f_ref: np.ndarray,
) -> np.ndarray:
    """The LQR's per-axis states (2, 6) (x, v, phi, phi', s, s'): the ball's position and
    velocity (2,), the plate's tilt phi (2,) (with the tilt the plan's specific force f_ref
    (3,) makes: phi + f_t / f_n) and its rate, the shift (2,) and its rate
    (`plate_balancer.lqr_state_reference`'s operations)."""
    f_n = -f_ref[2]
    state = np.empty((2, 6))
    for i in range(2):
        state[i, 0], state[i, 1] = position[i], velocity[i]
        state[i, 2], state[i, 3] = phi[i] + f_ref[i] / f_n, phi_rate[i]
        state[i, 4], state[i, 5] = shift[i], shift_rate[i]
    return state


@numba.njit(cache=True)
def lqr_command(
    state: np.ndarray,
    K_centre: np.ndarray,
    K_rim: np.ndarray,
    rim: tuple[float, float],
    max_tilt_accel: float,
    max_shift_accel: float,
) -> tuple[float, float, float, float]:
    """`lqr_balancing.LQRBalancer.command` for the per-axis states (2, 6): the centre and rim
    gains (2, 6) (rows contiguous) blended by the ball's distance from the centre between
    rim = (rim_from, rim_full) m (`LQRBalancer.rim_share`, `LQRBalancer.gains`), then
    u = -state @ K.T (numpy's product), each command bounded in norm over the two axes: the
    tilt's (x, y) rad/s^2, then the shift's (x, y) m/s^2."""
    x, y = state[0, 0], state[1, 0]
    r = np.sqrt(x * x + y * y)
    share = (r - rim[0]) / (rim[1] - rim[0])
    share = 0.0 if 0.0 > share else share  # (Python's max(share, 0.0), then min(., 1.0))
    share = 1.0 if 1.0 < share else share
    K = np.empty((2, 6))
    for i in range(2):
        for j in range(6):
            K[i, j] = (1.0 - share) * K_centre[i, j] + share * K_rim[i, j]
    u = np.empty((2, 2))
    matmul_nt(-state, K, u)
    t_x, t_y = _bounded(u[0, 0], u[1, 0], max_tilt_accel)
    s_x, s_y = _bounded(u[0, 1], u[1, 1], max_shift_accel)
    return t_x, t_y, s_x, s_y


@numba.njit(cache=True)
def _bounded(x: float, y: float, bound: float) -> tuple[float, float]:
    norm = np.sqrt(x * x + y * y)
    if norm > bound:
        return x * (bound / norm), y * (bound / norm)
    return x, y


@numba.njit(cache=True)
def _max0(v: float) -> float:
    """Python's max(v, 0.0) (v itself unless 0.0 is greater: -0.0 and NaN stay)."""
    return 0.0 if 0.0 > v else v


@numba.njit(cache=True)
def second_order_accelerate(
    y: np.ndarray, rate: np.ndarray, accel: np.ndarray, dt: float, bound: float, brake: float
) -> tuple[np.ndarray, np.ndarray]:
    """`plate_balancer._SecondOrder.accelerate` on (2,) vectors: the new (y, rate), the same
    operations as its plain-float form."""
    y0, y1, r0, r1 = y[0], y[1], rate[0] + dt * accel[0], rate[1] + dt * accel[1]
    norm = np.sqrt(y0 * y0 + y1 * y1)
    if np.isfinite(brake) and norm > 0.0:
        o0, o1 = y0 / norm, y1 / norm  # outward
        speed = r0 * o0 + r1 * o1
        allowed = np.sqrt(2.0 * brake * _max0(bound - norm))
        if speed > allowed:
            r0, r1 = r0 - (speed - allowed) * o0, r1 - (speed - allowed) * o1
    y0, y1 = y0 + dt * r0, y1 + dt * r1
    norm = np.sqrt(y0 * y0 + y1 * y1)
    if norm > bound:
        o0, o1 = y0 / norm, y1 / norm
        y0, y1 = bound * o0, bound * o1
        outward_rate = _max0(r0 * o0 + r1 * o1)
        r0, r1 = r0 - outward_rate * o0, r1 - outward_rate * o1
    return np.array([y0, y1]), np.array([r0, r1])


@numba.njit(cache=True)
def lqr_law(
    estimate: tuple[np.ndarray, np.ndarray],
    measured: tuple[np.ndarray, np.ndarray],
    f_ref: np.ndarray,
    tilt: tuple[np.ndarray, np.ndarray],
    shift: tuple[np.ndarray, np.ndarray],
    gains: tuple[np.ndarray, np.ndarray, float, float, float, float],
    dt: float,
    bounds: tuple[float, float, float, float],
) -> np.ndarray:
    """One period of the LQR balancing law (`plate_balancer.PlateBalancer._law`'s LQR
    branch) in one call: the state (`lqr_state`) from the ball's ``estimate`` (position,
    velocity (2,)), the ``measured`` tilt and rate (2,), the plan's specific force f_ref (3,)
    and the ``shift`` (y, rate (2,)); the command (`lqr_command`, ``gains`` = (K_centre,
    K_rim (2, 6), rim_from, rim_full m, max tilt accel, max shift accel)); the ``tilt`` and
    the shift (y, rate) moved on by dt s (`second_order_accelerate`, ``bounds`` = (max tilt
    rad, its brake, max shift m, its brake)). Rows (4, 2): the tilt's y and rate, the shift's
    y and rate (new, each row a fresh period's)."""
    state = lqr_state(estimate[0], estimate[1], measured[0], measured[1], shift[0], shift[1], f_ref)
    K_centre, K_rim, rim_from, rim_full, max_tilt_accel, max_shift_accel = gains
    t_x, t_y, s_x, s_y = lqr_command(
        state, K_centre, K_rim, (rim_from, rim_full), max_tilt_accel, max_shift_accel
    )
    max_tilt, tilt_brake, max_shift, shift_brake = bounds
    out = np.empty((4, 2))
    y, rate = second_order_accelerate(
        tilt[0], tilt[1], np.array([t_x, t_y]), dt, max_tilt, tilt_brake
    )
    out[0], out[1] = y, rate
    y, rate = second_order_accelerate(
        shift[0], shift[1], np.array([s_x, s_y]), dt, max_shift, shift_brake
    )
    out[2], out[3] = y, rate
    return out


def warm_up() -> None:
    """Compile (or load from the disk cache) the kernels now, with the argument types the
    balancer passes, so that the first catch does not pay for it."""
    x, P, two = np.zeros((2, 3)), np.zeros((2, 3, 3)), np.ones(2)
    kalman_step(x, P, 0.001, two, (0.0,) * 4, (1.0, 0.0, 1.0), two, two, True)
    six = np.ones(6)
    beyond_limits(six, six, 0.001, six, six, six, six, six, six)
    range_bounds(np.ones((6, 2)), 0.01, six)
    second_order_accelerate(two, two, two, 0.001, 1.0, np.inf)
    lqr_state(two, two, two, two, two, two, six[:3])
    if HAVE_BLAS:
        from scipy.linalg import lapack

        work, iwork, _ = lapack.dgelsd_lwork(5, 6, 1, 1e-9)
        R, J = np.eye(3), np.eye(6)
        joint_offsets(J, R, (two, two, 0.1), six, six, six, int(work), int(iwork))
        balancing_step(J, R, two, two, 0.1, six, six, np.ones((6, 2)), 0.01, int(work),
                       int(iwork), six, 0.001, six, six)  # fmt: skip
        frame = plate_frame(R, six[:3], six, six)
        ft_contact(frame, six[:3], six[:3], 1.0, six[:3], R, 0.01)
        encoder_twist(J, six, six, True, 0.001)
        poses_and_jacobians(np.ones(6), six, six)
        encoders_and_plan(np.ones(6), six, six, six, six, six, True, six[:3], six[:3], 0.001)
        plan_motion(J, R, R, six, six[:3], six, six[:3], 0.001)
        ball_acceleration(0.6, 0.1, 0.0, x, frame)
        ft_std(frame, 0.003, 1e-4)
        ft_reading(R, six[:3], six, six, six[:3], six[:3], 1.0, six[:3], R, 0.01)
        filter_input((0.6, 0.1, 0.0), x, frame, 0.003, 1e-4)
        K = np.ones((2, 6))
        lqr_command(K, K, K, (0.08, 0.12), 1.0, 1.0)
        pair = (two, two)
        lqr_law(pair, pair, six[:3], pair, pair, (K, K, 0.08, 0.12, 1.0, 1.0), 0.001,
                (0.1, np.inf, 0.02, np.inf))  # fmt: skip
