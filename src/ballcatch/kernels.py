"""Compiled (numba) kernels: the planner's hot loops.

* the spherical-wrist arm's kinematics (with shoulder and lateral offsets), the same
  mathematics as the numpy functions of `ballcatch.robot.kinematics` (which stay as the
  readable reference; the tests hold the two to 1e-12): forward kinematics, the geometric
  Jacobian and the eight IK branches, for N joint vectors or poses at once;
* a batched 6x6 linear solve, the screen of many joint quintics, and the RK4 integration of a
  flight with quadratic drag (`ballcatch.estimation.prediction.DragPrediction`).

One loop over N with scalars inside costs about a tenth of the vectorised numpy for the batch
sizes the planner uses (tens to a few thousand), where numpy's per-call overhead dominates.
Compiled on first use and cached on disk (``cache=True``); `warm_up` loads them all.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ballcatch.fused import fma

_WRIST_SINGULAR = 1e-10
_SHOULDER_SINGULAR = 1e-12


def dense(a, dtype=np.float64) -> np.ndarray:
    """``a`` as a C-contiguous, writeable array of ``dtype`` (copied only if it is not one):
    what every kernel takes. A read-only array (a broadcast, a frozen value's field) would
    make numba load another compiled signature on its first use, during a plan."""
    return np.require(a, dtype, ("C", "W"))


@numba.njit(cache=True)
def _wrap(a: float) -> float:
    """Wrap to (-pi, pi] like `kinematics.wrap_angle`."""
    return math.pi - np.mod(math.pi - a, 2.0 * math.pi)


@numba.njit(cache=True)
def fk(g: np.ndarray, Q: np.ndarray):
    """Tool positions (N, 3) and rotations (N, 3, 3) of joint vectors Q (N, 6); ``g`` is
    `ArmGeometry.vector` (d1, a1, lateral, a2, d4, d6)."""
    d1, a1, lat, a2, d4, d6 = g[0], g[1], g[2], g[3], g[4], g[5]
    n = Q.shape[0]
    P = np.empty((n, 3))
    R = np.empty((n, 3, 3))
    for k in range(n):
        c1, s1 = math.cos(Q[k, 0]), math.sin(Q[k, 0])
        c2, s2 = math.cos(Q[k, 1]), math.sin(Q[k, 1])
        c23, s23 = math.cos(Q[k, 1] + Q[k, 2]), math.sin(Q[k, 1] + Q[k, 2])
        c4, s4 = math.cos(Q[k, 3]), math.sin(Q[k, 3])
        c5, s5 = math.cos(Q[k, 4]), math.sin(Q[k, 4])
        c6, s6 = math.cos(Q[k, 5]), math.sin(Q[k, 5])
        # R_arm = Rz(q1) Ry(q2 + q3), wrist = Rz(q4) Ry(q5) Rz(q6)
        A00, A01, A02 = c1 * c23, -s1, c1 * s23
        A10, A11, A12 = s1 * c23, c1, s1 * s23
        A20, A21, A22 = -s23, 0.0, c23
        W00 = c4 * c5 * c6 - s4 * s6
        W01 = -c4 * c5 * s6 - s4 * c6
        W02 = c4 * s5
        W10 = s4 * c5 * c6 + c4 * s6
        W11 = -s4 * c5 * s6 + c4 * c6
        W12 = s4 * s5
        W20, W21, W22 = -s5 * c6, s5 * s6, c5
        R[k, 0, 0] = A00 * W00 + A01 * W10 + A02 * W20
        R[k, 0, 1] = A00 * W01 + A01 * W11 + A02 * W21
        R[k, 0, 2] = A00 * W02 + A01 * W12 + A02 * W22
        R[k, 1, 0] = A10 * W00 + A11 * W10 + A12 * W20
        R[k, 1, 1] = A10 * W01 + A11 * W11 + A12 * W21
        R[k, 1, 2] = A10 * W02 + A11 * W12 + A12 * W22
        R[k, 2, 0] = A20 * W00 + A21 * W10 + A22 * W20
        R[k, 2, 1] = A20 * W01 + A21 * W11 + A22 * W21
        R[k, 2, 2] = A20 * W02 + A21 * W12 + A22 * W22
        # the elbow: Rz(q1) (a1 + a2 s2, lat, d1 + a2 c2), the offsets added last so that
        # a zero-offset arm gets the same bits as the formula without them
        ex = a2 * c1 * s2 + (a1 * c1 - lat * s1)
        ey = a2 * s1 * s2 + (a1 * s1 + lat * c1)
        ez = d1 + a2 * c2
        P[k, 0] = ex + d4 * A02 + d6 * R[k, 0, 2]
        P[k, 1] = ey + d4 * A12 + d6 * R[k, 1, 2]
        P[k, 2] = ez + d4 * A22 + d6 * R[k, 2, 2]
    return P, R


@numba.njit(cache=True)
def jacobian(g: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Geometric Jacobians (N, 6, 6) of the tool frame, linear rows first (world frame)."""
    d1, a1, lat, a2, d4, d6 = g[0], g[1], g[2], g[3], g[4], g[5]
    n = Q.shape[0]
    J = np.empty((n, 6, 6))
    axes = np.empty((6, 3))
    origins = np.zeros((6, 3))
    for k in range(n):
        c1, s1 = math.cos(Q[k, 0]), math.sin(Q[k, 0])
        c2, s2 = math.cos(Q[k, 1]), math.sin(Q[k, 1])
        c23, s23 = math.cos(Q[k, 1] + Q[k, 2]), math.sin(Q[k, 1] + Q[k, 2])
        c4, s4 = math.cos(Q[k, 3]), math.sin(Q[k, 3])
        c5, s5 = math.cos(Q[k, 4]), math.sin(Q[k, 4])
        A00, A10, A20 = c1 * c23, s1 * c23, -s23
        A01, A11, A21 = -s1, c1, 0.0
        A02, A12, A22 = c1 * s23, s1 * s23, c23
        ex = a2 * c1 * s2 + (a1 * c1 - lat * s1)
        ey = a2 * s1 * s2 + (a1 * s1 + lat * c1)
        ez = d1 + a2 * c2
        wx, wy, wz = ex + d4 * A02, ey + d4 * A12, ez + d4 * A22
        # tool z: R_arm [c4 s5, s4 s5, c5]
        tx = A00 * c4 * s5 + A01 * s4 * s5 + A02 * c5
        ty = A10 * c4 * s5 + A11 * s4 * s5 + A12 * c5
        tz = A20 * c4 * s5 + A21 * s4 * s5 + A22 * c5
        px, py, pz = wx + d6 * tx, wy + d6 * ty, wz + d6 * tz
        axes[0, 0], axes[0, 1], axes[0, 2] = 0.0, 0.0, 1.0
        axes[1, 0], axes[1, 1], axes[1, 2] = A01, A11, A21
        axes[2, 0], axes[2, 1], axes[2, 2] = A01, A11, A21
        axes[3, 0], axes[3, 1], axes[3, 2] = A02, A12, A22
        axes[4, 0] = -A00 * s4 + A01 * c4
        axes[4, 1] = -A10 * s4 + A11 * c4
        axes[4, 2] = -A20 * s4 + A21 * c4
        axes[5, 0], axes[5, 1], axes[5, 2] = tx, ty, tz
        origins[1, 0], origins[1, 1], origins[1, 2] = c1 * a1, s1 * a1, d1
        origins[2, 0], origins[2, 1], origins[2, 2] = ex, ey, ez
        origins[3, 0], origins[3, 1], origins[3, 2] = ex, ey, ez
        origins[4, 0], origins[4, 1], origins[4, 2] = wx, wy, wz
        origins[5, 0], origins[5, 1], origins[5, 2] = wx, wy, wz
        for i in range(6):
            ax, ay, az = axes[i, 0], axes[i, 1], axes[i, 2]
            lx, ly, lz = px - origins[i, 0], py - origins[i, 1], pz - origins[i, 2]
            J[k, 0, i] = ay * lz - az * ly
            J[k, 1, i] = az * lx - ax * lz
            J[k, 2, i] = ax * ly - ay * lx
            J[k, 3, i] = ax
            J[k, 4, i] = ay
            J[k, 5, i] = az
    return J


@numba.njit(cache=True)
def _ik_one(g, P, R, k, b, out):
    """Branch b (0-7, `kinematics.BRANCHES` order) of pose k into out (6,); reachable?"""
    d1, a1, lat, a2, d4, d6 = g[0], g[1], g[2], g[3], g[4], g[5]
    wx = P[k, 0] - d6 * R[k, 0, 2]
    wy = P[k, 1] - d6 * R[k, 1, 2]
    wz = P[k, 2] - d6 * R[k, 2, 2]
    radial = math.hypot(wx, wy)
    height = wz - d1
    heading = math.atan2(wy, wx) if radial > _SHOULDER_SINGULAR else 0.0
    shoulder = 1.0 if (b // 4) == 0 else -1.0
    elbow = 1.0 if ((b // 2) % 2) == 0 else -1.0
    wrist = 1.0 if (b % 2) == 0 else -1.0
    # the wrist centre in the turret's frame is (x, lat, .), x = +-sqrt(radial^2 - lat^2):
    # q1 = heading - atan2(lat, x), written so that a zero-offset arm gets the bits of the
    # formula without offsets (x = +-radial, q1 = heading or heading + pi)
    inside = radial * radial - lat * lat
    front = radial if lat == 0.0 else math.sqrt(max(inside, 0.0))
    x = shoulder * front
    turn = math.atan2(lat, front)
    q1 = _wrap(heading + (0.0 if shoulder > 0 else math.pi) - shoulder * turn)
    reach = x - a1
    cos_q3 = (reach * reach + height * height - a2 * a2 - d4 * d4) / (2.0 * a2 * d4)
    reachable = abs(cos_q3) <= 1.0 + 1e-12 and inside >= -1e-12
    cos_q3 = min(1.0, max(-1.0, cos_q3))
    q3 = elbow * math.acos(cos_q3)
    q2 = _wrap(math.atan2(reach, height) - math.atan2(d4 * math.sin(q3), a2 + d4 * math.cos(q3)))
    c1, s1 = math.cos(q1), math.sin(q1)
    c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
    # M = R_arm^T R
    m00 = c1 * c23 * R[k, 0, 0] + s1 * c23 * R[k, 1, 0] - s23 * R[k, 2, 0]
    m02 = c1 * c23 * R[k, 0, 2] + s1 * c23 * R[k, 1, 2] - s23 * R[k, 2, 2]
    m10 = -s1 * R[k, 0, 0] + c1 * R[k, 1, 0]
    m12 = -s1 * R[k, 0, 2] + c1 * R[k, 1, 2]
    m20 = c1 * s23 * R[k, 0, 0] + s1 * s23 * R[k, 1, 0] + c23 * R[k, 2, 0]
    m22 = c1 * s23 * R[k, 0, 2] + s1 * s23 * R[k, 1, 2] + c23 * R[k, 2, 2]
    sin_q5 = math.hypot(m02, m12)
    q5 = wrist * math.atan2(sin_q5, m22)
    if sin_q5 < _WRIST_SINGULAR:
        q4 = 0.0 if wrist > 0 else math.pi
    else:
        q4 = math.atan2(m12, m02) + (0.0 if wrist > 0 else math.pi)
    ca, sa, cb, sb = math.cos(q4), math.sin(q4), math.cos(q5), math.sin(q5)
    cos_q6 = cb * (ca * m00 + sa * m10) - sb * m20
    sin_q6 = -sa * m00 + ca * m10
    out[0] = q1
    out[1] = q2
    out[2] = q3
    out[3] = _wrap(q4)
    out[4] = q5
    out[5] = math.atan2(sin_q6, cos_q6)
    return reachable


@numba.njit(cache=True)
def ik_branches(g: np.ndarray, P: np.ndarray, R: np.ndarray):
    """The eight IK branches of tool poses P (N, 3), R (N, 3, 3): Q (N, 8, 6) in (-pi, pi]
    and reachable (N, 8), in the branch order of `kinematics.BRANCHES`."""
    n = P.shape[0]
    Q = np.zeros((n, 8, 6))
    reachable = np.zeros((n, 8), dtype=np.bool_)
    for k in range(n):
        for b in range(8):
            reachable[k, b] = _ik_one(g, P, R, k, b, Q[k, b])
    return Q, reachable


@numba.njit(cache=True)
def ik_branch(g: np.ndarray, P: np.ndarray, R: np.ndarray, b: np.ndarray):
    """One IK branch per pose: branch b[k] (0-7) of pose k; Q (N, 6) and reachable (N,)."""
    n = P.shape[0]
    Q = np.zeros((n, 6))
    reachable = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        reachable[k] = _ik_one(g, P, R, k, b[k], Q[k])
    return Q, reachable


@numba.njit(cache=True)
def branch_of(g: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """The IK branch index (0-7, `kinematics.BRANCHES` order) of joint vectors Q (N, 6): the
    shoulder +1 when the wrist centre lies in front of joint 1 (x >= 0 in the turret's frame),
    elbow the sign of q3, wrist that of q5 (0 counts as +1), like `kinematics.arm_branch`."""
    a1, a2, d4 = g[1], g[3], g[4]
    n = Q.shape[0]
    out = np.zeros(n, dtype=np.int64)
    for k in range(n):
        x = a1 + a2 * math.sin(Q[k, 1]) + d4 * math.sin(Q[k, 1] + Q[k, 2])
        shoulder_back = x < -1e-9
        elbow_down = Q[k, 2] < 0.0
        wrist_down = Q[k, 4] < 0.0
        out[k] = 4 * shoulder_back + 2 * elbow_down + wrist_down
    return out


@numba.njit(cache=True)
def solve6(A: np.ndarray, b: np.ndarray):
    """x (N, 6) with A x = b for A (N, 6, 6), b (N, 6), by Gaussian elimination with partial
    pivoting; singular (N,) True where a pivot is below 1e-12 of the matrix's largest entry
    (x is inf there)."""
    n = A.shape[0]
    x = np.empty((n, 6))
    singular = np.zeros(n, dtype=np.bool_)
    M = np.empty((6, 7))
    for k in range(n):
        scale = 0.0
        for i in range(6):
            for j in range(6):
                M[i, j] = A[k, i, j]
                scale = max(scale, abs(A[k, i, j]))
            M[i, 6] = b[k, i]
        bad = scale == 0.0
        for c in range(6):
            p = c
            for r in range(c + 1, 6):
                if abs(M[r, c]) > abs(M[p, c]):
                    p = r
            if abs(M[p, c]) <= 1e-12 * scale:
                bad = True
                break
            if p != c:
                for j in range(7):
                    M[c, j], M[p, j] = M[p, j], M[c, j]
            for r in range(c + 1, 6):
                f = M[r, c] / M[c, c]
                for j in range(c, 7):
                    M[r, j] -= f * M[c, j]
        if bad:
            singular[k] = True
            for i in range(6):
                x[k, i] = np.inf
            continue
        for i in range(5, -1, -1):
            acc = M[i, 6]
            for j in range(i + 1, 6):
                acc -= M[i, j] * x[k, j]
            x[k, i] = acc / M[i, i]
    return x, singular


@numba.njit(cache=True)
def quintic_screen(
    T: np.ndarray,
    q0: np.ndarray,
    v0: np.ndarray,
    a0: np.ndarray,
    q1: np.ndarray,
    v1: np.ndarray,
    a1: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    vmax: np.ndarray,
    samples: int,
    keep: bool,
):
    """Joint quintics of durations T (k,) between boundary states (each (k, 6)), sampled at
    ``samples`` evenly spaced points: the peak joint-speed load max |qd| / vmax (k,), the joint
    (0-5) of it (k,), whether every sample lies in [low, high] (k,), and with ``keep`` the
    sampled positions (k, samples, 6) (else an empty array)."""
    k = T.shape[0]
    load = np.zeros(k)
    joint = np.zeros(k, dtype=np.int64)
    inside = np.ones(k, dtype=np.bool_)
    q_out = np.empty((k if keep else 0, samples, 6))
    for m in range(k):
        t = T[m]
        for i in range(6):
            p0, d0, c0 = q0[m, i], v0[m, i] * t, a0[m, i] * t * t
            p1, d1, c1 = q1[m, i], v1[m, i] * t, a1[m, i] * t * t
            dp = p1 - (p0 + d0 + 0.5 * c0)
            dv = d1 - (d0 + c0)
            da = c1 - c0
            k3 = 10.0 * dp - 4.0 * dv + 0.5 * da
            k4 = -15.0 * dp + 7.0 * dv - da
            k5 = 6.0 * dp - 3.0 * dv + 0.5 * da
            k2 = 0.5 * c0
            for j in range(samples):
                s = j / (samples - 1)
                pos = p0 + s * (d0 + s * (k2 + s * (k3 + s * (k4 + s * k5))))
                vel = (d0 + s * (2.0 * k2 + s * (3.0 * k3 + s * (4.0 * k4 + s * 5.0 * k5)))) / t
                if keep:
                    q_out[m, j, i] = pos
                if pos < low[i] - 1e-9 or pos > high[i] + 1e-9:
                    inside[m] = False
                r = abs(vel) / vmax[i]
                if r > load[m]:
                    load[m] = r
                    joint[m] = i
    return load, joint, inside, q_out


@numba.njit(cache=True)
def drag_flight(p0: np.ndarray, v0: np.ndarray, g: np.ndarray, k: float, h: float, n: int):
    """Fixed-step RK4 of a = g - k |v| v from p0, v0 (3,): positions and velocities at the n + 1
    steps (n + 1, 6), step h (s)."""
    out = np.empty((n + 1, 6))
    px, py, pz = p0[0], p0[1], p0[2]
    vx, vy, vz = v0[0], v0[1], v0[2]
    gx, gy, gz = g[0], g[1], g[2]
    out[0, 0], out[0, 1], out[0, 2], out[0, 3], out[0, 4], out[0, 5] = px, py, pz, vx, vy, vz
    for i in range(1, n + 1):
        c1 = k * math.sqrt(vx * vx + vy * vy + vz * vz)
        a1x, a1y, a1z = gx - c1 * vx, gy - c1 * vy, gz - c1 * vz
        v2x, v2y, v2z = vx + 0.5 * h * a1x, vy + 0.5 * h * a1y, vz + 0.5 * h * a1z
        c2 = k * math.sqrt(v2x * v2x + v2y * v2y + v2z * v2z)
        a2x, a2y, a2z = gx - c2 * v2x, gy - c2 * v2y, gz - c2 * v2z
        v3x, v3y, v3z = vx + 0.5 * h * a2x, vy + 0.5 * h * a2y, vz + 0.5 * h * a2z
        c3 = k * math.sqrt(v3x * v3x + v3y * v3y + v3z * v3z)
        a3x, a3y, a3z = gx - c3 * v3x, gy - c3 * v3y, gz - c3 * v3z
        v4x, v4y, v4z = vx + h * a3x, vy + h * a3y, vz + h * a3z
        c4 = k * math.sqrt(v4x * v4x + v4y * v4y + v4z * v4z)
        a4x, a4y, a4z = gx - c4 * v4x, gy - c4 * v4y, gz - c4 * v4z
        px += h / 6 * (vx + 2 * v2x + 2 * v3x + v4x)
        py += h / 6 * (vy + 2 * v2y + 2 * v3y + v4y)
        pz += h / 6 * (vz + 2 * v2z + 2 * v3z + v4z)
        vx += h / 6 * (a1x + 2 * a2x + 2 * a3x + a4x)
        vy += h / 6 * (a1y + 2 * a2y + 2 * a3y + a4y)
        vz += h / 6 * (a1z + 2 * a2z + 2 * a3z + a4z)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4], out[i, 5] = px, py, pz, vx, vy, vz
    return out


@numba.njit(cache=True)
def hermite_flight(
    t: np.ndarray, t0: float, h: float, ps: np.ndarray, vs: np.ndarray, g: np.ndarray, k: float
):
    """Positions, velocities and accelerations (n, 3) at times t (n,) of a flight tabulated at
    steps t0 + i h (positions ps, velocities vs, (m, 3)): cubic Hermite between the steps, the
    acceleration g - k |v| v of the interpolated velocity."""
    n = t.shape[0]
    m = ps.shape[0]
    P = np.empty((n, 3))
    V = np.empty((n, 3))
    A = np.empty((n, 3))
    for j in range(n):
        i = int((t[j] - t0) / h)
        i = min(max(i, 0), m - 2)
        s = (t[j] - (t0 + h * i)) / h
        s2, s3 = s * s, s * s * s
        for c in range(3):
            p0, p1, v0, v1 = ps[i, c], ps[i + 1, c], vs[i, c], vs[i + 1, c]
            P[j, c] = (
                (2 * s3 - 3 * s2 + 1) * p0
                + (s3 - 2 * s2 + s) * h * v0
                + (-2 * s3 + 3 * s2) * p1
                + (s3 - s2) * h * v1
            )
            V[j, c] = (
                (6 * s2 - 6 * s) * (p0 - p1) / h + (3 * s2 - 4 * s + 1) * v0 + (3 * s2 - 2 * s) * v1
            )
        speed = math.sqrt(V[j, 0] ** 2 + V[j, 1] ** 2 + V[j, 2] ** 2)
        for c in range(3):
            A[j, c] = g[c] - k * speed * V[j, c]
    return P, V, A


_WARM = False


def warm_up() -> None:
    """Compile (or load from the disk cache) every kernel now, with tiny inputs, so that the
    first planning call does not pay for it (a real controller warms up before the throw)."""
    global _WARM
    if _WARM:
        return
    q = np.zeros((1, 6))
    g = np.array([0.4, 0.0, 0.0, 0.45, 0.45, 0.2])
    P, R = fk(g, q)
    jacobian(g, q)
    ik_branches(g, P, R)
    ik_branch(g, P, R, np.zeros(1, dtype=np.int64))
    branch_of(g, q)
    solve6(np.eye(6)[None].copy(), np.ones((1, 6)))
    z = np.zeros((1, 6))
    quintic_screen(np.ones(1), z, z, z, z, z, z, -np.ones(6), np.ones(6), np.ones(6), 4, True)
    table = drag_flight(np.zeros(3), np.ones(3), np.array([0.0, 0.0, -9.81]), 0.02, 0.02, 2)
    hermite_flight(np.zeros(1), 0.0, 0.02, table[:, :3].copy(), table[:, 3:].copy(),
                   np.array([0.0, 0.0, -9.81]), 0.02)  # fmt: skip
    quintic_coefficients(1.0, 1.0, 1.0, 1.0, 1.0, *np.zeros((6, 6)))
    safety_flags(np.zeros((6, 6)), np.zeros((7, 6)), np.zeros(6, dtype=np.int64), 0.001, 0.1,
                 np.zeros(3), np.eye(3), np.zeros(3), 0.1, np.zeros(4))  # fmt: skip
    z6 = np.zeros(6)
    computed_torque(np.ones((5, 6)), z6, z6, z6, z6, z6, z6, np.zeros(6, dtype=np.int64))
    quintic_state(0.0, np.zeros((6, 6)))
    _WARM = True


@numba.njit(cache=True)
def quintic_coefficients(T, T2, T3, T4, T5, p0, v0, a0, p1, v1, a1):
    """`ballcatch.planning.quintic.quintic_coefficients_reference` for (n,) boundary states:
    the coefficients (6, n) of a quintic of duration T (s) with the powers T2..T5 of T given
    (Python's ``T**k``, so that they are the reference's to the bit), each entry computed with
    the reference's operations in its order."""
    n = p0.shape[0]
    k = np.empty((6, n))
    for j in range(n):
        dp = p1[j] - (p0[j] + v0[j] * T + 0.5 * a0[j] * T2)
        dv = v1[j] - (v0[j] + a0[j] * T)
        da = a1[j] - a0[j]
        k[0, j], k[1, j], k[2, j] = p0[j], v0[j], 0.5 * a0[j]
        k[3, j] = (10.0 * dp - 4.0 * dv * T + 0.5 * da * T2) / T3
        k[4, j] = (-15.0 * dp + 7.0 * dv * T - da * T2) / T4
        k[5, j] = (6.0 * dp - 3.0 * dv * T + 0.5 * da * T2) / T5
    return k


#: `safety_flags`' bits: which of the safety supervisor's checks may have seen a violation.
SAFETY_RANGE, SAFETY_SPEED, SAFETY_TORQUE, SAFETY_WORKSPACE = 1, 2, 4, 8


@numba.njit(cache=True)
def safety_flags(rows, limits, periods, dt, longest, p, R, wrist, d6, shape):
    """The safety supervisor's per-period checks on floats, with the comparisons of its float
    checks (`ballcatch.control.safety`; NaN compares false, |-0.0| = 0.0): which of them saw
    something (`SAFETY_RANGE` | `SAFETY_SPEED` | `SAFETY_TORQUE` | `SAFETY_WORKSPACE`; 0:
    nothing), the events themselves left to the float checks.

    Args:
        rows: (6, n) q_d, qd_d, q, qd (rad, rad/s; commanded, then measured), the torque sent
            and the torque demanded (N m).
        limits: (7, n) commanded lower and upper range, measured lower and upper range (rad),
            speed limit (rad/s), torque sent's limit, torque limit (N m).
        periods: (n,) int64, each joint's consecutive periods of demanded torque beyond its
            limit: updated in place.
        dt, longest: the control period and the saturation time allowed, s.
        p, R, wrist: the plate centre (3,) m, its rotation (3, 3), the wrist centre (3,) m.
        d6: the wrist centre's distance behind the plate along its z axis, m, or NaN: with a
            number the wrist centre is ``p - d6 R[:, 2]`` (`AnalyticKinematics.wrist_points`'
            operations) and ``wrist`` is not read.
        shape: plate radius, floor margin, keep-out radius and height, m (4,).

    The workspace is flagged with a slack (1e-6 m above the floor margin, 1e-9 of the keep-out
    radius): its float check computes the rim with Python's ``**`` and the radius with
    Python's hypot, which may differ from these in the last bit; the slack only sends a period
    near a limit to that check, which decides.
    """
    n = limits.shape[1]
    flags = 0
    for j in range(n):
        if rows[0, j] < limits[0, j] or rows[0, j] > limits[1, j]:
            flags |= SAFETY_RANGE
        if rows[2, j] < limits[2, j] or rows[2, j] > limits[3, j]:
            flags |= SAFETY_RANGE
        if abs(rows[1, j]) > limits[4, j] or abs(rows[3, j]) > limits[4, j]:
            flags |= SAFETY_SPEED
        if abs(rows[4, j]) > limits[5, j]:
            flags |= SAFETY_TORQUE
        periods[j] = periods[j] + 1 if abs(rows[5, j]) > limits[6, j] else 0
        if periods[j] * dt > longest:
            flags |= SAFETY_TORQUE
    if math.isnan(d6):
        wx, wy, wz = wrist[0], wrist[1], wrist[2]
    else:
        wx, wy, wz = p[0] - d6 * R[0, 2], p[1] - d6 * R[1, 2], p[2] - d6 * R[2, 2]
    tilt = 1.0 - R[2, 2] * R[2, 2]
    rim = p[2] - shape[0] * math.sqrt(tilt if tilt > 0.0 else 0.0)
    floor = shape[1] + 1e-6
    if rim < floor or wz < floor:
        flags |= SAFETY_WORKSPACE
    reach = shape[2] * (1.0 + 1e-9)
    if math.hypot(p[0], p[1]) < reach and p[2] < shape[3]:
        flags |= SAFETY_WORKSPACE
    if math.hypot(wx, wy) < reach and wz < shape[3]:
        flags |= SAFETY_WORKSPACE
    return flags


@numba.njit(cache=True)
def computed_torque(law, q_d, qd_d, q, qd, feedforward, smooth, count):
    """The joint controller's control law on (n,) floats with numpy's element-wise operations
    in their order (`JointController.torque_reference`): tau = kp (q_d - q) + kd (qd_d - qd),
    plus the feed-forward, plus friction times ``smooth`` (tanh(qd_d / eps), numpy's: its
    tanh is not libm's), then the torque sent clamped to the limits as np.minimum(np.maximum(
    tau, low), high) (NaN stays NaN; the limits are not zeros).

    Args:
        law: (5, n) kp (N m/rad), kd (N m s/rad), the friction f_c, the lower and upper torque
            limits (N m).
        count: (n,) int64 saturated periods per joint, incremented in place.

    Returns:
        (tau (n,), sent (n,), saturated (n,) bool): demanded and sent torques, N m, and
        where they differ.
    """
    n = q_d.shape[0]
    tau = np.empty(n)
    sent = np.empty(n)
    saturated = np.empty(n, dtype=np.bool_)
    for j in range(n):
        value = law[0, j] * (q_d[j] - q[j]) + law[1, j] * (qd_d[j] - qd[j])
        value = value + feedforward[j]
        value = value + law[2, j] * smooth[j]
        clamped = value
        if value < law[3, j]:
            clamped = law[3, j]
        if clamped > law[4, j]:
            clamped = law[4, j]
        tau[j], sent[j] = value, clamped
        saturated[j] = clamped != value
        count[j] += saturated[j]
    return tau, sent, saturated


@numba.njit(cache=True)
def quintic_state(s, k):
    """`QuinticSegment.evaluate`'s product ``basis @ k`` at the local time s (s) inside the
    segment: rows (3, n) position, velocity, acceleration, the basis entries computed as the
    numpy form computes them and each sum as OpenBLAS's dgemm sums it for these shapes (fused
    multiply-adds j = 0..5 from zero; `ballcatch.planning.quintic` checks once that numpy's
    matmul agrees before using it). ``k``: (6, n) C-contiguous coefficients."""
    s2, s3 = s * s, s * s * s
    basis = np.empty((3, 6))
    basis[0, 0], basis[0, 1], basis[0, 2] = 1.0, s, s2
    basis[0, 3], basis[0, 4], basis[0, 5] = s3, s3 * s, s3 * s2
    basis[1, 0], basis[1, 1], basis[1, 2] = 0.0, 1.0, 2.0 * s
    basis[1, 3], basis[1, 4], basis[1, 5] = 3.0 * s2, 4.0 * s3, 5.0 * s3 * s
    basis[2, 0], basis[2, 1], basis[2, 2] = 0.0, 0.0, 2.0
    basis[2, 3], basis[2, 4], basis[2, 5] = 6.0 * s, 12.0 * s2, 20.0 * s3
    n = k.shape[1]
    out = np.empty((3, n))
    for i in range(3):
        for j in range(n):
            acc = fma(basis[i, 0], k[0, j], 0.0)
            for m in range(1, 6):
                acc = fma(basis[i, m], k[m, j], acc)
            out[i, j] = acc
    return out
