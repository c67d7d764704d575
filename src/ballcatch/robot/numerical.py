"""Numerical kinematics for any six-joint serial arm: the chain read from the MuJoCo model,
damped least squares for the inverse, multi-start for its branches.

The chain (every body from the world to the tool site's, each with at most one hinge) is
taken from the compiled ``MjModel`` once: body offsets, joint axes and anchors, the site's
frame. Forward kinematics and the Jacobian are then a few 3x3 products per body in a
compiled loop; the conformance test holds them to MuJoCo's ``mj_kinematics`` and
``mj_jacSite`` to 1e-9. (Calling MuJoCo itself per iteration would cost tens of microseconds of
Python for each of the hundreds of iterations of a multi-start solve.)

Inverse kinematics, one pose (`dls_solve`): from a start q, repeat
``dq = J^T (J J^T + lambda^2 I)^-1 e`` (Levenberg-Marquardt damping lambda^2 = 1e-3 |e|^2,
vanishing at the solution, so the last steps are Gauss-Newton's), e = (position error,
orientation error 0.5 sum_i r_i x r*_i), each step at most 0.5 rad, until |e| < 1e-10 (a start
still 1e-3 away after 25 steps is given up).
`ik_branches` starts from a fixed set of seeds spread over the joint ranges (a scrambled Sobol
sequence, the same for every pose) and keeps the distinct solutions, up to 16 (at a singularity
with a continuum of solutions, the wrist's q4 + q6, the slots fill with points of it). The
module's constants are compiled into the kernels (numba): change them before the first call.
A *branch* of this solver is where damped least squares goes from the reference:
`ik_on_branch` starts from the reference configuration, `follow_path` from the previous pose of
the path, and `branch_of` gives every configuration the one label 0 ("the reference's own").
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numba
import numpy as np
from scipy.stats import qmc

from ballcatch.kernels import _wrap
from ballcatch.robot import kinematics
from ballcatch.robot.kinematics import Array, wrap_angle

#: A pose counts as reached below this residual (m and rad, Euclidean over the six errors).
TOLERANCE = 1e-10
#: Iterations of damped least squares per start.
MAX_ITERATIONS = 60
#: A start still this far (m and rad) after this many iterations is given up.
STALL_ITERATIONS, STALL_ERROR = 25, 1e-3
#: Two solutions closer than this (rad, max norm after wrapping) are one. At a singularity the
#: joints are known only to about the square root of the residual, so not tighter.
SAME_SOLUTION = 1e-4


@dataclasses.dataclass(frozen=True, eq=False)
class Chain:
    """The serial chain from the world to the tool site, in the model's terms.

    Attributes:
        pos: (L, 3) each body's offset in its parent, m.
        rot: (L, 3, 3) each body's rotation in its parent.
        joint: (L,) index 0-5 of the body's hinge among the arm joints, -1 for none.
        axis: (L, 3) the hinge axis in the body frame (unit).
        anchor: (L, 3) the hinge anchor in the body frame, m.
        site_pos: (3,) the tool site in the last body, m.
        site_rot: (3, 3) its rotation in the last body.
        extension: how far the tool frame lies beyond the site along its z axis, m.
    """

    pos: Array
    rot: Array
    joint: Array
    axis: Array
    anchor: Array
    site_pos: Array
    site_rot: Array
    extension: float = 0.0

    @classmethod
    def from_model(cls, model: mujoco.MjModel, joint_names: tuple[str, ...], site: str) -> Chain:
        """Read the chain to ``site``; raises ValueError if it is not a serial chain of the
        named hinges (each body at most one joint, every named joint on the path)."""
        index = {model.joint(name).id: i for i, name in enumerate(joint_names)}
        bodies = []
        body = int(model.site(site).bodyid[0])
        while body != 0:
            bodies.append(body)
            body = int(model.body_parentid[body])
        bodies.reverse()
        pos, rot, joint, axis, anchor, seen = [], [], [], [], [], []
        for b in bodies:
            n = int(model.body_jntnum[b])
            if n > 1:
                raise ValueError(f"body {model.body(b).name!r} has {n} joints; one at most")
            pos.append(model.body_pos[b].copy())
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, model.body_quat[b])
            rot.append(R.reshape(3, 3))
            if n == 1:
                j = int(model.body_jntadr[b])
                if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or j not in index:
                    name = model.joint(j).name
                    raise ValueError(f"joint {name!r} is not one of the arm's hinges")
                joint.append(index[j])
                seen.append(index[j])
                axis.append(model.jnt_axis[j] / np.linalg.norm(model.jnt_axis[j]))
                anchor.append(model.jnt_pos[j].copy())
            else:
                joint.append(-1)
                axis.append(np.zeros(3))
                anchor.append(np.zeros(3))
        if sorted(seen) != list(range(len(joint_names))):
            raise ValueError(f"the path to site {site!r} does not carry every arm joint once")
        R_site = np.empty(9)
        mujoco.mju_quat2Mat(R_site, model.site_quat[model.site(site).id])
        return cls(
            pos=np.array(pos),
            rot=np.array(rot),
            joint=np.array(joint, dtype=np.int64),
            axis=np.array(axis),
            anchor=np.array(anchor),
            site_pos=model.site_pos[model.site(site).id].copy(),
            site_rot=R_site.reshape(3, 3),
        )

    def arrays(self) -> tuple:
        return (self.pos, self.rot, self.joint, self.axis, self.anchor, self.site_pos,
                self.site_rot, float(self.extension))  # fmt: skip


@numba.njit(cache=True)
def _pose(pos, rot, joint, axis, anchor, site_pos, site_rot, ext, q, p_out, R_out, z, o):
    """Tool pose of q (6,) into p_out (3,), R_out (3, 3); joint axes z (6, 3) and anchors
    o (6, 3) in the world frame. Scalar loops: no allocation in the solver's inner loop."""
    p0, p1, p2 = 0.0, 0.0, 0.0
    R = np.empty((3, 3))
    T = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = 1.0 if i == j else 0.0
    for b in range(pos.shape[0]):
        # p += R pos[b]; R = R rot[b]
        x, y, w = pos[b, 0], pos[b, 1], pos[b, 2]
        p0 += R[0, 0] * x + R[0, 1] * y + R[0, 2] * w
        p1 += R[1, 0] * x + R[1, 1] * y + R[1, 2] * w
        p2 += R[2, 0] * x + R[2, 1] * y + R[2, 2] * w
        for i in range(3):
            for j in range(3):
                T[i, j] = R[i, 0] * rot[b, 0, j] + R[i, 1] * rot[b, 1, j] + R[i, 2] * rot[b, 2, j]
        R[:, :] = T
        i = joint[b]
        if i < 0:
            continue
        ax, ay, az = axis[b, 0], axis[b, 1], axis[b, 2]
        hx, hy, hz = anchor[b, 0], anchor[b, 1], anchor[b, 2]
        # the anchor in the world, before and after the turn: the body turns about it
        wx = p0 + R[0, 0] * hx + R[0, 1] * hy + R[0, 2] * hz
        wy = p1 + R[1, 0] * hx + R[1, 1] * hy + R[1, 2] * hz
        wz = p2 + R[2, 0] * hx + R[2, 1] * hy + R[2, 2] * hz
        for r in range(3):
            z[i, r] = R[r, 0] * ax + R[r, 1] * ay + R[r, 2] * az
        o[i, 0], o[i, 1], o[i, 2] = wx, wy, wz
        c, s = math.cos(q[i]), math.sin(q[i])
        v = 1.0 - c  # Rodrigues: Rj = c I + s [a]x + (1 - c) a a^T
        J00, J01, J02 = c + v * ax * ax, v * ax * ay - s * az, v * ax * az + s * ay
        J10, J11, J12 = v * ay * ax + s * az, c + v * ay * ay, v * ay * az - s * ax
        J20, J21, J22 = v * az * ax - s * ay, v * az * ay + s * ax, c + v * az * az
        for r in range(3):
            T[r, 0] = R[r, 0] * J00 + R[r, 1] * J10 + R[r, 2] * J20
            T[r, 1] = R[r, 0] * J01 + R[r, 1] * J11 + R[r, 2] * J21
            T[r, 2] = R[r, 0] * J02 + R[r, 1] * J12 + R[r, 2] * J22
        R[:, :] = T
        p0 = wx - (R[0, 0] * hx + R[0, 1] * hy + R[0, 2] * hz)
        p1 = wy - (R[1, 0] * hx + R[1, 1] * hy + R[1, 2] * hz)
        p2 = wz - (R[2, 0] * hx + R[2, 1] * hy + R[2, 2] * hz)
    for i in range(3):
        for j in range(3):
            R_out[i, j] = (R[i, 0] * site_rot[0, j] + R[i, 1] * site_rot[1, j]
                           + R[i, 2] * site_rot[2, j])  # fmt: skip
    sx, sy, sw = site_pos[0], site_pos[1], site_pos[2]
    p_out[0] = p0 + R[0, 0] * sx + R[0, 1] * sy + R[0, 2] * sw + ext * R_out[0, 2]
    p_out[1] = p1 + R[1, 0] * sx + R[1, 1] * sy + R[1, 2] * sw + ext * R_out[1, 2]
    p_out[2] = p2 + R[2, 0] * sx + R[2, 1] * sy + R[2, 2] * sw + ext * R_out[2, 2]


@numba.njit(cache=True)
def chain_fk(pos, rot, joint, axis, anchor, site_pos, site_rot, ext, Q):
    """Tool poses (N, 3), (N, 3, 3) and the wrist points (N, 3) (joint 5's anchor) of Q (N, 6)."""
    n = Q.shape[0]
    P, R, W = np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 3))
    z, o = np.empty((6, 3)), np.empty((6, 3))
    for k in range(n):
        _pose(pos, rot, joint, axis, anchor, site_pos, site_rot, ext, Q[k], P[k], R[k], z, o)
        W[k] = o[4]
    return P, R, W


@numba.njit(cache=True)
def _jac(p, z, o, J):
    for i in range(6):
        lx, ly, lz = p[0] - o[i, 0], p[1] - o[i, 1], p[2] - o[i, 2]
        J[0, i] = z[i, 1] * lz - z[i, 2] * ly
        J[1, i] = z[i, 2] * lx - z[i, 0] * lz
        J[2, i] = z[i, 0] * ly - z[i, 1] * lx
        J[3, i], J[4, i], J[5, i] = z[i, 0], z[i, 1], z[i, 2]


@numba.njit(cache=True)
def chain_jacobian(pos, rot, joint, axis, anchor, site_pos, site_rot, ext, Q):
    """Geometric Jacobians (N, 6, 6) of the tool frame, linear rows first."""
    n = Q.shape[0]
    J = np.empty((n, 6, 6))
    p, R, z, o = np.empty(3), np.empty((3, 3)), np.empty((6, 3)), np.empty((6, 3))
    for k in range(n):
        _pose(pos, rot, joint, axis, anchor, site_pos, site_rot, ext, Q[k], p, R, z, o)
        _jac(p, z, o, J[k])
    return J


@numba.njit(cache=True)
def dls_solve(pos, rot, joint, axis, anchor, site_pos, site_rot, ext, p_t, R_t, q0, out):
    """Damped least squares from q0 (6,) to the pose (p_t (3,), R_t (3, 3)); the solution into
    out (6,); returns whether it converged (residual below `TOLERANCE`)."""
    q = out
    q[:] = q0
    p, R, z, o = np.empty(3), np.empty((3, 3)), np.empty((6, 3)), np.empty((6, 3))
    J = np.empty((6, 6))
    A = np.empty((6, 6))
    e = np.empty(6)
    y = np.empty(6)
    dq = np.empty(6)
    for iteration in range(MAX_ITERATIONS):
        _pose(pos, rot, joint, axis, anchor, site_pos, site_rot, ext, q, p, R, z, o)
        for r in range(3):
            e[r] = p_t[r] - p[r]
        e[3], e[4], e[5] = 0.0, 0.0, 0.0
        for c in range(3):  # 0.5 sum_c R[:, c] x R_t[:, c]
            e[3] += 0.5 * (R[1, c] * R_t[2, c] - R[2, c] * R_t[1, c])
            e[4] += 0.5 * (R[2, c] * R_t[0, c] - R[0, c] * R_t[2, c])
            e[5] += 0.5 * (R[0, c] * R_t[1, c] - R[1, c] * R_t[0, c])
        error2 = 0.0
        for r in range(6):
            error2 += e[r] * e[r]
        if error2 < TOLERANCE * TOLERANCE:
            # the error vanishes at a half turn too (sin pi = 0): converged only if the
            # rotations agree, trace(R^T R_t) = 3
            trace = 0.0
            for r in range(3):
                for c in range(3):
                    trace += R[r, c] * R_t[r, c]
            if trace > 2.0:
                return True
            for r in range(6):  # a half turn off: kick the wrist out of the flip
                q[r] += 0.3
        if iteration >= STALL_ITERATIONS and error2 > STALL_ERROR**2:
            return False  # still far after this many steps: a start that stalls
        _jac(p, z, o, J)
        damping = 1e-3 * error2 + 1e-14
        for r in range(6):
            for c in range(r + 1):
                acc = 0.0
                for m in range(6):
                    acc += J[r, m] * J[c, m]
                A[r, c] = acc
            A[r, r] += damping
        if not _cholesky_solve(A, e, y):
            return False
        largest = 0.0
        for m in range(6):
            acc = 0.0
            for r in range(6):
                acc += J[r, m] * y[r]
            dq[m] = acc
            largest = max(largest, abs(acc))
        scale = 0.5 / largest if largest > 0.5 else 1.0
        for m in range(6):
            q[m] += scale * dq[m]
    return False


@numba.njit(cache=True)
def _cholesky_solve(A, b, x):
    """x = A^-1 b for a symmetric positive definite A (6, 6) given by its lower triangle (A is
    overwritten by its Cholesky factor); False if A is not positive definite."""
    n = 6
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if d <= 0.0:
            return False
        d = math.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, n):
            acc = A[i, j]
            for k in range(j):
                acc -= A[i, k] * A[j, k]
            A[i, j] = acc / d
    for i in range(n):  # L y = b
        acc = b[i]
        for k in range(i):
            acc -= A[i, k] * x[k]
        x[i] = acc / A[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        acc = x[i]
        for k in range(i + 1, n):
            acc -= A[k, i] * x[k]
        x[i] = acc / A[i, i]
    return True


@numba.njit(cache=True)
def multi_start(pos, rot, joint, axis, anchor, site_pos, site_rot, ext, P, R, seeds, slots):
    """The distinct solutions of poses P (N, 3), R (N, 3, 3) from every seed (S, 6): Q (N,
    slots, 6) wrapped to (-pi, pi], in the order found, and reachable (N, slots)."""
    n = P.shape[0]
    Q = np.zeros((n, slots, 6))
    found = np.zeros((n, slots), dtype=np.bool_)
    q, w = np.empty(6), np.empty(6)
    for k in range(n):
        count = 0
        for s in range(seeds.shape[0]):
            if count == slots:
                break
            if not dls_solve(pos, rot, joint, axis, anchor, site_pos, site_rot, ext,
                             P[k], R[k], seeds[s], q):  # fmt: skip
                continue
            for i in range(6):
                w[i] = _wrap(q[i])
            new = True
            for m in range(count):
                # the distance of wrapped angles: one near +-pi may land on either side
                d = np.abs(w - Q[k, m])
                if np.max(np.minimum(d, 2.0 * np.pi - d)) < SAME_SOLUTION:
                    new = False
                    break
            if new:
                Q[k, count] = w
                found[k, count] = True
                count += 1
    return Q, found


@numba.njit(cache=True)
def from_references(pos, rot, joint, axis, anchor, site_pos, site_rot, ext, P, R, Q0, chained):
    """One solution per pose, damped least squares from Q0[k] (N, 6), or with ``chained`` from
    the previous pose's solution (Q0[0] for the first): Q (N, 6) and converged (N,)."""
    n = P.shape[0]
    Q = np.zeros((n, 6))
    ok = np.zeros(n, dtype=np.bool_)
    start = Q0[0].copy()
    for k in range(n):
        if not chained:
            start = Q0[k].copy()
        ok[k] = dls_solve(pos, rot, joint, axis, anchor, site_pos, site_rot, ext,
                          P[k], R[k], start, Q[k])  # fmt: skip
        if chained and ok[k]:
            start = Q[k].copy()
    return Q, ok


def default_seeds(joint_limits: Array, n: int = 64) -> Array:
    """``n`` starts spread over the joint ranges (clipped to one turn), (n, 6): a scrambled
    Sobol sequence with a fixed seed, the same for every pose and every run."""
    low = np.maximum(joint_limits[:, 0], -np.pi)
    high = np.minimum(joint_limits[:, 1], np.pi)
    m = max(0, math.ceil(math.log2(n)))
    unit = qmc.Sobol(d=6, scramble=True, seed=15).random_base2(m)[:n]
    return np.ascontiguousarray(low + unit * (high - low))


@dataclasses.dataclass(frozen=True, eq=False)
class NumericalKinematics:
    """`Kinematics` by damped least squares on the model's chain (see the module docstring)."""

    chain: Chain
    seeds: Array
    name: str = "numerical"
    n_branches: int = 16

    @classmethod
    def from_model(
        cls, model: mujoco.MjModel, joint_names: tuple[str, ...], site: str,
        joint_limits: Array, n_seeds: int = 64,
    ) -> NumericalKinematics:  # fmt: skip
        return cls(Chain.from_model(model, joint_names, site), default_seeds(joint_limits, n_seeds))

    def _flat(self, q: Array) -> tuple[Array, tuple[int, ...]]:
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (6,):
            raise ValueError(f"q: expected shape (..., 6), got {q.shape}")
        return np.ascontiguousarray(q.reshape(-1, 6)), q.shape[:-1]

    def fk(self, q: Array) -> tuple[Array, Array]:
        flat, lead = self._flat(q)
        P, R, _ = chain_fk(*self.chain.arrays(), flat)
        return P.reshape(*lead, 3), R.reshape(*lead, 3, 3)

    def jacobian(self, q: Array) -> Array:
        flat, lead = self._flat(q)
        return chain_jacobian(*self.chain.arrays(), flat).reshape(*lead, 6, 6)

    def wrist_points(self, q: Array) -> Array:
        flat, lead = self._flat(q)
        return chain_fk(*self.chain.arrays(), flat)[2].reshape(*lead, 3)

    @staticmethod
    def _poses(P: Array, R: Array) -> tuple[Array, Array]:
        P = np.ascontiguousarray(np.asarray(P, dtype=float).reshape(-1, 3))
        R = np.ascontiguousarray(np.asarray(R, dtype=float).reshape(-1, 3, 3))
        return P, R

    def ik_branches(self, P: Array, R: Array) -> tuple[Array, Array]:
        P, R = self._poses(P, R)
        return multi_start(*self.chain.arrays(), P, R, self.seeds, self.n_branches)

    def ik_on_branch(
        self, P: Array, R: Array, branch: Array, reference: Array
    ) -> tuple[Array, Array]:
        P, R = self._poses(P, R)
        Q0 = np.ascontiguousarray(np.broadcast_to(np.asarray(reference, dtype=float), (len(P), 6)))
        Q, ok = from_references(*self.chain.arrays(), P, R, Q0, False)
        return wrap_angle(Q), ok

    def ik_solutions(self, p: Array, R: Array, joint_limits: Array) -> list[Array]:
        Q, reachable = self.ik_branches(p[None], R[None])
        candidates = []
        for q in Q[0][reachable[0]]:
            candidates.extend(kinematics._range_twins(tuple(q), joint_limits))
        return kinematics._unique(candidates)

    def branch_of(self, q: Array) -> Array:
        return np.zeros(len(np.asarray(q, dtype=float).reshape(-1, 6)), dtype=np.int64)

    def follow_path(self, q_start: Array, P: Array, R: Array) -> tuple[Array, Array]:
        P, R = self._poses(P, R)
        q_start = np.asarray(q_start, dtype=float)
        Q, ok = from_references(*self.chain.arrays(), P, R, q_start[None].copy(), True)
        Q = np.unwrap(Q, axis=0)
        Q += 2.0 * np.pi * np.round((q_start - Q[0]) / (2.0 * np.pi))
        return Q, ok

    def extended(self, length: float) -> NumericalKinematics:
        chain = dataclasses.replace(self.chain, extension=self.chain.extension + length)
        return dataclasses.replace(self, chain=chain)
