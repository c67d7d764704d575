"""Analytic kinematics of a six-axis arm with a spherical wrist (Pieper's class).

Structure (the RX90B and TX90 class; see ``models/*/README.md``), at q = 0 the arm points up::

    joint 1: z   at the base
    joint 2: y   d1 above the base, a1 in front of the joint-1 axis       (shoulder)
    joint 3: y   a2 further along the arm, ``lateral`` aside along y      (elbow)
    joint 4: z   along the forearm
    joint 5: y   at the wrist centre, d4 from the elbow
    joint 6: z   at the wrist centre; the tool frame is d6 further along its z axis

so that ``R_world_tool = Rz(q1) Ry(q2 + q3) Rz(q4) Ry(q5) Rz(q6)``. The RX90B model has no
offsets (a1 = lateral = 0); the TX90 has both (50 mm each). The lateral offset keeps the
forearm in a plane ``lateral`` from the joint-1 axis, so joint 1 has two solutions
(``atan2`` of the wrist centre, less ``atan2(lateral, +-sqrt(r^2 - lateral^2))``) and the
shoulder-elbow pair is the planar two-link problem as before.

All functions are pure and vectorised: joint vectors may carry leading batch dimensions,
``q`` of shape (..., 6) gives positions (..., 3), rotations (..., 3, 3), Jacobians (..., 6, 6).
`forward_kinematics`, `geometric_jacobian` and `ik_branches` run compiled kernels
(`ballcatch.kernels`, numba); the numpy functions ``*_reference`` here are the same
mathematics written out, and the tests hold the two together to 1e-12.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Two solutions closer than this (rad, max norm) are the same solution.
_SAME_SOLUTION = 1e-9
#: sin(q5) below this is the wrist singularity (joints 4 and 6 aligned).
_WRIST_SINGULAR = 1e-10
#: Wrist-centre distance from the joint-1 axis below this is the shoulder singularity (m).
_SHOULDER_SINGULAR = 1e-12


def rot_y(angle: Array | float) -> Array:
    """Rotation about y by ``angle`` (rad), shape (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros((*np.shape(c), 3, 3))
    R[..., 0, 0] = R[..., 2, 2] = c
    R[..., 0, 2] = s
    R[..., 2, 0] = -s
    R[..., 1, 1] = 1.0
    return R


def rot_z(angle: Array | float) -> Array:
    """Rotation about z by ``angle`` (rad), shape (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros((*np.shape(c), 3, 3))
    R[..., 0, 0] = R[..., 1, 1] = c
    R[..., 0, 1] = -s
    R[..., 1, 0] = s
    R[..., 2, 2] = 1.0
    return R


def wrap_angle(angle: Array | float) -> Array:
    """Wrap to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


@dataclass(frozen=True)
class ArmGeometry:
    """Link lengths of the spherical-wrist arm, m.

    Attributes:
        d1: height of the shoulder (joint 2 axis) above the base.
        a2: shoulder to elbow (upper arm).
        d4: elbow to wrist centre (forearm).
        d6: wrist centre to the tool frame (flange + F/T sensor + plate).
        a1: the shoulder's offset in front of the joint-1 axis (at q = 0, along x).
        lateral: the forearm's offset aside from the joint-1 axis, along the joint-2 axis.
    """

    d1: float
    a2: float
    d4: float
    d6: float
    a1: float = 0.0
    lateral: float = 0.0

    @functools.cached_property
    def vector(self) -> Array:
        """(d1, a1, lateral, a2, d4, d6): what the compiled kernels take (one array, made
        once: read it, do not change it)."""
        return np.array([self.d1, self.a1, self.lateral, self.a2, self.d4, self.d6])

    @property
    def reach(self) -> float:
        """Distance from the shoulder to the farthest tool point (offsets left out), m."""
        return self.a2 + self.d4 + self.d6


def _assemble(entries: list) -> Array:
    """Entries of equal shape (...) in nested lists -> array (..., *list shape).

    A single pose (scalar entries) needs no axis moves; skipping them halves its cost.
    """
    array = np.array(entries)
    depth = 2 if isinstance(entries[0], list) else 1
    if array.ndim == depth:
        return array
    return np.moveaxis(array, tuple(range(depth)), tuple(range(-depth, 0)))


def _chain(geometry: ArmGeometry, q: Array) -> tuple[Array, ...]:
    """Closed-form poses along the chain for ``q`` (..., 6).

    Returns the tool position (..., 3), the tool rotation (..., 3, 3), the arm rotation
    ``R_arm = Rz(q1) Ry(q2 + q3)`` (..., 3, 3), the elbow and the wrist centre (..., 3), and
    sin/cos of q4 (for the joint-5 axis). Written entry by entry so that a single pose costs a few
    microseconds and a batch of poses is one pass of array arithmetic.
    """
    g = geometry
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (6,):
        raise ValueError(f"q: expected shape (..., 6), got {q.shape}")
    qT = q if q.ndim == 1 else np.moveaxis(q, -1, 0)  # qT[i]: a scalar or a (...) array
    c, s = np.cos(qT), np.sin(qT)
    c1, s1, c2, s2, c4, s4, c5, s5, c6, s6 = (
        c[0],
        s[0],
        c[1],
        s[1],
        c[3],
        s[3],
        c[4],
        s[4],
        c[5],
        s[5],
    )
    c23, s23 = np.cos(qT[1] + qT[2]), np.sin(qT[1] + qT[2])
    zero = 0.0 * c1

    arm = [[c1 * c23, -s1, c1 * s23], [s1 * c23, c1, s1 * s23], [-s23, zero, c23]]
    wrist = [  # Rz(q4) Ry(q5) Rz(q6)
        [c4 * c5 * c6 - s4 * s6, -c4 * c5 * s6 - s4 * c6, c4 * s5],
        [s4 * c5 * c6 + c4 * s6, -s4 * c5 * s6 + c4 * c6, s4 * s5],
        [-s5 * c6, s5 * s6, c5],
    ]
    tool_rot = [
        [sum(arm[i][k] * wrist[k][j] for k in range(3)) for j in range(3)] for i in range(3)
    ]
    elbow = [  # Rz(q1) (a1 + a2 s2, lateral, d1 + a2 c2), the offsets added last (kernels.fk)
        g.a2 * c1 * s2 + (g.a1 * c1 - g.lateral * s1),
        g.a2 * s1 * s2 + (g.a1 * s1 + g.lateral * c1),
        g.d1 + g.a2 * c2,
    ]
    wrist_centre = [elbow[i] + g.d4 * arm[i][2] for i in range(3)]
    tool = [wrist_centre[i] + g.d6 * tool_rot[i][2] for i in range(3)]
    return (
        _assemble(tool),
        _assemble(tool_rot),
        _assemble(arm),
        _assemble(elbow),
        _assemble(wrist_centre),
        (c4, s4),
    )


def _flat(q: Array) -> tuple[Array, tuple[int, ...]]:
    """Joint vectors (..., 6) as the (N, 6) array the kernels take, and the leading shape."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (6,):
        raise ValueError(f"q: expected shape (..., 6), got {q.shape}")
    flat = q.reshape(-1, 6)
    flags = flat.flags
    if flags.c_contiguous and flags.writeable:  # what `kernels.dense` would return as it is
        return flat, q.shape[:-1]
    from ballcatch import kernels

    return kernels.dense(flat), q.shape[:-1]


def forward_kinematics(geometry: ArmGeometry, q: Array) -> tuple[Array, Array]:
    """Tool pose for joint angles ``q`` (..., 6), rad.

    Returns:
        ``(p_world_tool (..., 3) m, R_world_tool (..., 3, 3))``.
    """
    from ballcatch import kernels

    flat, lead = _flat(q)
    g = geometry
    P, R = kernels.fk(g.vector, flat)
    return P.reshape(*lead, 3), R.reshape(*lead, 3, 3)


def geometric_jacobian(geometry: ArmGeometry, q: Array) -> Array:
    """Geometric Jacobian of the tool frame in the world frame, shape (..., 6, 6) (the compiled
    kernel of `geometric_jacobian_reference`, which documents it)."""
    from ballcatch import kernels

    flat, lead = _flat(q)
    g = geometry
    return kernels.jacobian(g.vector, flat).reshape(*lead, 6, 6)


def forward_kinematics_reference(geometry: ArmGeometry, q: Array) -> tuple[Array, Array]:
    """`forward_kinematics` in numpy (the reference of the compiled kernel)."""
    tool, rotation, *_ = _chain(geometry, q)
    return tool, rotation


def geometric_jacobian_reference(geometry: ArmGeometry, q: Array) -> Array:
    """Geometric Jacobian of the tool frame in the world frame, shape (..., 6, 6).

    Rows 0-2 map joint rates to the tool point's linear velocity (m/s), rows 3-5 to the tool's
    angular velocity (rad/s), both in world coordinates (MuJoCo's ``mj_jacSite`` convention).
    Column i is ``[z_i x (p_tool - o_i); z_i]`` for joint axis z_i through the point o_i.
    """
    tool, rotation, arm, elbow, wrist, (c4, s4) = _chain(geometry, q)
    z_up = np.zeros_like(tool)
    z_up[..., 2] = 1.0
    z_shoulder = arm[..., :, 1]  # joints 2 and 3: the arm's y axis
    z_forearm = arm[..., :, 2]
    z_wrist = (
        arm[..., :, 0] * -np.asarray(s4)[..., None] + arm[..., :, 1] * np.asarray(c4)[..., None]
    )
    axes = np.stack([z_up, z_shoulder, z_shoulder, z_forearm, z_wrist, rotation[..., :, 2]], -2)
    shoulder = np.zeros_like(tool)
    shoulder[..., 0] = geometry.a1 * arm[..., 1, 1]  # cos q1
    shoulder[..., 1] = -geometry.a1 * arm[..., 0, 1]  # sin q1
    shoulder[..., 2] = geometry.d1
    origins = np.stack([np.zeros_like(tool), shoulder, elbow, elbow, wrist, wrist], -2)
    (ax, ay, az), (lx, ly, lz) = (
        np.moveaxis(axes, -1, 0),
        np.moveaxis(tool[..., None, :] - origins, -1, 0),
    )
    rows = [ay * lz - az * ly, az * lx - ax * lz, ax * ly - ay * lx, ax, ay, az]  # z_i x lever_i
    return np.stack(rows, -2)


def inverse_kinematics(
    geometry: ArmGeometry, p_world_tool: Array, R_world_tool: Array, joint_limits: Array
) -> list[Array]:
    """All joint solutions (each (6,), rad) that reach a tool pose within the joint limits.

    The shoulder gives up to two arm directions (front/back), the elbow up to two (up/down),
    the wrist two (flip); joints whose range exceeds 2*pi add their 2*pi-shifted twins.
    At the wrist singularity (q5 = 0) joint 4 is set to 0 and joint 6 takes the whole rotation
    about the forearm; at the shoulder singularity (wrist centre on the joint-1 axis) joint 1 is
    set to 0. An unreachable pose gives an empty list; nothing raises for a finite pose.
    Near the elbow singularity (arm stretched) the elbow angle is known only to about 1e-7 rad
    (acos near 1), so a branch lying on a joint limit there may be lost.

    Args:
        p_world_tool: (3,) tool position, m.
        R_world_tool: (3, 3) tool rotation (orthonormal).
        joint_limits: (6, 2) lower and upper joint limits, rad.
    """
    g = geometry
    p = np.asarray(p_world_tool, dtype=float).reshape(3)
    R = np.asarray(R_world_tool, dtype=float).reshape(3, 3)
    limits = np.asarray(joint_limits, dtype=float)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(R))):
        return []

    wrist = p - g.d6 * R[:, 2]
    radial = float(np.hypot(wrist[0], wrist[1]))
    height = float(wrist[2] - g.d1)
    heading = float(np.arctan2(wrist[1], wrist[0])) if radial > _SHOULDER_SINGULAR else 0.0
    inside = radial**2 - g.lateral**2
    if inside < -1e-12:
        return []
    front = radial if g.lateral == 0.0 else math.sqrt(max(inside, 0.0))
    turn = math.atan2(g.lateral, front)

    arm_solutions: list[tuple[float, float, float]] = []
    for shoulder in (1.0, -1.0):  # q1 = heading - atan2(lateral, x), x = shoulder * front
        q1 = heading + (0.0 if shoulder > 0 else np.pi) - shoulder * turn
        reach_x = shoulder * front - g.a1
        cos_q3 = (reach_x**2 + height**2 - g.a2**2 - g.d4**2) / (2.0 * g.a2 * g.d4)
        if abs(cos_q3) > 1.0 + 1e-12:
            continue
        cos_q3 = float(np.clip(cos_q3, -1.0, 1.0))
        for q3 in (np.arccos(cos_q3), -np.arccos(cos_q3)):
            q2 = np.arctan2(reach_x, height) - np.arctan2(
                g.d4 * np.sin(q3), g.a2 + g.d4 * np.cos(q3)
            )
            arm_solutions.append((float(wrap_angle(q1)), float(wrap_angle(q2)), float(q3)))

    candidates: list[tuple[float, ...]] = []
    for q1, q2, q3 in arm_solutions:
        R_arm = rot_z(q1) @ rot_y(q2 + q3)
        for wrist_angles in _wrist_solutions(R_arm.T @ R):
            candidates.extend(_range_twins((q1, q2, q3, *wrist_angles), limits))
    return _unique(candidates)


def _unique(candidates: list[tuple[float, ...]]) -> list[Array]:
    """Drop repeated solutions (they arise at singularities), keeping the first of each."""
    if not candidates:
        return []
    q = np.array(candidates)
    distance = np.max(np.abs(q[:, None, :] - q[None, :, :]), axis=-1)
    first = np.argmax(distance < _SAME_SOLUTION, axis=1)  # index of the first equal solution
    return [q[i] for i in range(len(q)) if first[i] == i]


def _wrist_solutions(M: Array) -> list[tuple[float, float, float]]:
    """ZYZ angles (q4, q5, q6) with ``Rz(q4) Ry(q5) Rz(q6) = M``, both wrist branches."""
    sin_q5 = float(np.hypot(M[0, 2], M[1, 2]))
    if sin_q5 < _WRIST_SINGULAR:
        if M[2, 2] > 0.0:  # q5 = 0: only q4 + q6 is determined
            q6 = float(np.arctan2(M[1, 0], M[0, 0]))
            return [(0.0, 0.0, q6), (np.pi, 0.0, float(wrap_angle(q6 - np.pi)))]
        q6 = float(np.arctan2(M[1, 0], -M[0, 0]))  # q5 = pi: only q4 - q6 is determined
        return [(0.0, np.pi, q6), (0.0, -np.pi, q6)]
    q5 = float(np.arctan2(sin_q5, M[2, 2]))
    q4 = float(np.arctan2(M[1, 2], M[0, 2]))
    solutions = []
    for a, b in ((q4, q5), (float(wrap_angle(q4 + np.pi)), -q5)):
        # q6 from what remains once q4 and q5 are undone: near the wrist singularity this keeps
        # the errors of q4 and q6 cancelling (two independent atan2 of tiny entries would not)
        # first column of Ry(-b) Rz(-a) M = Rz(q6)
        ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
        cos_q6 = cb * (ca * M[0, 0] + sa * M[1, 0]) - sb * M[2, 0]
        sin_q6 = -sa * M[0, 0] + ca * M[1, 0]
        solutions.append((a, b, math.atan2(sin_q6, cos_q6)))
    return solutions


def _range_twins(q: tuple[float, ...], limits: Array) -> list[tuple[float, ...]]:
    """``q`` and its 2*pi-shifted twins on each joint, kept where inside ``limits`` (6, 2)."""
    tolerance = 1e-9  # rad: a solution this close outside a limit is moved onto it
    options = []
    for value, (low, high) in zip(q, limits, strict=True):
        inside = [
            min(max(v, low), high)
            for v in (value - 2.0 * math.pi, value, value + 2.0 * math.pi)
            if low - tolerance <= v <= high + tolerance
        ]
        if not inside:
            return []
        options.append(inside)
    return list(itertools.product(*options))


def arm_branch(geometry: ArmGeometry, q: Array) -> tuple[int, int, int]:
    """The IK branch of a joint vector: (shoulder, elbow, wrist), each +1 or -1.

    shoulder +1: the wrist centre lies in front of joint 1 (x >= 0 in the turret's frame,
    where the arm points at q2 > 0); elbow: the sign of q3; wrist: the sign of q5 (0 counts as
    +1).
    """
    g = geometry
    x = g.a1 + g.a2 * math.sin(q[1]) + g.d4 * math.sin(q[1] + q[2])
    shoulder = -1 if x < -1e-9 else 1
    return shoulder, 1 if q[2] >= 0 else -1, 1 if q[4] >= 0 else -1


def follow_path(
    geometry: ArmGeometry, q_start: Array, p_world_tool: Array, R_world_tool: Array
) -> tuple[Array, Array]:
    """Joint angles (N, 6) along a tool path (N, 3), (N, 3, 3), on the IK branch of ``q_start``,
    vectorised; joints are unwrapped along the path and start at the 2 pi twin nearest
    ``q_start``. Returns ``(Q, reachable)`` with ``reachable`` (N,) False where the branch
    cannot reach the pose (its angles there are meaningless).

    One branch for the whole path, as a real arm moves: switching branches needs a path through
    a singularity, which a catch trajectory does not take.
    """
    g = geometry
    shoulder, elbow, wrist_sign = arm_branch(g, q_start)
    P = np.asarray(p_world_tool, dtype=float).reshape(-1, 3)
    R = np.asarray(R_world_tool, dtype=float).reshape(-1, 3, 3)
    W = P - g.d6 * R[:, :, 2]
    radial = np.hypot(W[:, 0], W[:, 1])
    height = W[:, 2] - g.d1
    heading = np.arctan2(W[:, 1], W[:, 0])
    inside = radial**2 - g.lateral**2
    front = radial if g.lateral == 0.0 else np.sqrt(np.maximum(inside, 0.0))
    q1 = heading + (0.0 if shoulder > 0 else np.pi) - shoulder * np.arctan2(g.lateral, front)
    reach = shoulder * front - g.a1
    cos_q3 = (reach**2 + height**2 - g.a2**2 - g.d4**2) / (2.0 * g.a2 * g.d4)
    reachable = (np.abs(cos_q3) <= 1.0 + 1e-12) & (inside >= -1e-12)
    q3 = elbow * np.arccos(np.clip(cos_q3, -1.0, 1.0))
    q2 = np.arctan2(reach, height) - np.arctan2(g.d4 * np.sin(q3), g.a2 + g.d4 * np.cos(q3))
    M = np.swapaxes(rot_z(q1) @ rot_y(q2 + q3), -1, -2) @ R  # Rz(q4) Ry(q5) Rz(q6)
    q5 = wrist_sign * np.arctan2(np.hypot(M[:, 0, 2], M[:, 1, 2]), M[:, 2, 2])
    q4 = np.arctan2(M[:, 1, 2], M[:, 0, 2]) + (0.0 if wrist_sign > 0 else np.pi)
    ca, sa, cb, sb = np.cos(q4), np.sin(q4), np.cos(q5), np.sin(q5)
    cos_q6 = cb * (ca * M[:, 0, 0] + sa * M[:, 1, 0]) - sb * M[:, 2, 0]
    sin_q6 = -sa * M[:, 0, 0] + ca * M[:, 1, 0]
    q6 = np.arctan2(sin_q6, cos_q6)
    Q = np.unwrap(np.column_stack([q1, q2, q3, q4, q5, q6]), axis=0)
    Q += 2.0 * np.pi * np.round((np.asarray(q_start, dtype=float) - Q[0]) / (2.0 * np.pi))
    return Q, reachable


#: The eight IK branches as (shoulder, elbow, wrist) signs, in the order of `ik_branches`.
BRANCHES = np.array(list(itertools.product((1, -1), repeat=3)), dtype=float)


def ik_branches(geometry: ArmGeometry, p_world_tool: Array, R_world_tool: Array) -> tuple:
    """The eight IK branches of many tool poses at once (the compiled kernel of
    `ik_branches_reference`, which documents it): Q (N, 8, 6), reachable (N, 8)."""
    from ballcatch import kernels

    g = geometry
    P = kernels.dense(np.asarray(p_world_tool, dtype=float).reshape(-1, 3))
    R = kernels.dense(np.asarray(R_world_tool, dtype=float).reshape(-1, 3, 3))
    return kernels.ik_branches(g.vector, P, R)


def ik_branches_reference(geometry: ArmGeometry, p_world_tool: Array, R_world_tool: Array) -> tuple:
    """The eight IK branches of many tool poses at once, vectorised (the planner's hot path).

    Args:
        p_world_tool: (N, 3) tool positions, m.
        R_world_tool: (N, 3, 3) tool rotations.

    Returns:
        ``(Q, reachable)``: Q (N, 8, 6) joint angles in (-pi, pi] per branch of `BRANCHES`
        (shoulder +1: the wrist centre in front of joint 1, x >= 0 in the turret's frame;
        elbow: the sign of q3; wrist: the
        sign of q5), and reachable (N, 8), False where the arm cannot reach the wrist centre
        (the angles there are meaningless). Joint limits are not applied (`solutions_within`).
        At the singularities the conventions of `inverse_kinematics` hold: q5 = 0 gives
        q4 = 0 (wrist +1) or pi (wrist -1); a wrist centre on the joint-1 axis gives heading 0.
    """
    g = geometry
    P = np.asarray(p_world_tool, dtype=float).reshape(-1, 3)
    R = np.asarray(R_world_tool, dtype=float).reshape(-1, 3, 3)
    W = P - g.d6 * R[:, :, 2]
    radial = np.hypot(W[:, 0], W[:, 1])[:, None]
    height = (W[:, 2] - g.d1)[:, None]
    heading = np.where(radial[:, 0] > _SHOULDER_SINGULAR, np.arctan2(W[:, 1], W[:, 0]), 0.0)
    shoulder, elbow, wrist = BRANCHES[:, 0], BRANCHES[:, 1], BRANCHES[:, 2]
    inside = radial**2 - g.lateral**2
    front = radial if g.lateral == 0.0 else np.sqrt(np.maximum(inside, 0.0))
    turn = np.arctan2(g.lateral, front)
    q1 = wrap_angle(heading[:, None] + np.where(shoulder > 0, 0.0, np.pi) - shoulder * turn)
    reach = front * shoulder - g.a1
    cos_q3 = (reach**2 + height**2 - g.a2**2 - g.d4**2) / (2.0 * g.a2 * g.d4)
    reachable = (np.abs(cos_q3) <= 1.0 + 1e-12) & (inside >= -1e-12)
    q3 = elbow * np.arccos(np.clip(cos_q3, -1.0, 1.0))
    q2 = wrap_angle(
        np.arctan2(reach, height) - np.arctan2(g.d4 * np.sin(q3), g.a2 + g.d4 * np.cos(q3))
    )
    # M = R_arm^T R = Rz(q4) Ry(q5) Rz(q6), R_arm = Rz(q1) Ry(q2 + q3), entry by entry
    c1, s1 = np.cos(q1), np.sin(q1)
    c23, s23 = np.cos(q2 + q3), np.sin(q2 + q3)
    # rows of R_arm^T: [c1 c23, s1 c23, -s23], [-s1, c1, 0], [c1 s23, s1 s23, c23]
    r0 = R[:, None, 0, :]
    r1 = R[:, None, 1, :]
    r2 = R[:, None, 2, :]
    m_row0 = (c1 * c23)[..., None] * r0 + (s1 * c23)[..., None] * r1 - s23[..., None] * r2
    m_row1 = -s1[..., None] * r0 + c1[..., None] * r1
    m_row2 = (c1 * s23)[..., None] * r0 + (s1 * s23)[..., None] * r1 + c23[..., None] * r2
    sin_q5 = np.hypot(m_row0[..., 2], m_row1[..., 2])
    q5 = wrist * np.arctan2(sin_q5, m_row2[..., 2])
    singular = sin_q5 < _WRIST_SINGULAR
    q4 = np.where(
        singular,
        np.where(wrist > 0, 0.0, np.pi),
        np.arctan2(m_row1[..., 2], m_row0[..., 2]) + np.where(wrist > 0, 0.0, np.pi),
    )
    ca, sa, cb, sb = np.cos(q4), np.sin(q4), np.cos(q5), np.sin(q5)
    cos_q6 = cb * (ca * m_row0[..., 0] + sa * m_row1[..., 0]) - sb * m_row2[..., 0]
    sin_q6 = -sa * m_row0[..., 0] + ca * m_row1[..., 0]
    q6 = np.arctan2(sin_q6, cos_q6)
    Q = np.stack([q1, q2, q3, wrap_angle(q4), q5, q6], axis=-1)
    return Q, reachable


def solutions_within(
    Q: Array, reachable: Array, joint_limits: Array, reference: Array | None = None
) -> tuple[Array, Array]:
    """The joint solutions of `ik_branches` placed inside the joint ranges.

    For a joint whose range exceeds 2 pi (joints 4 and 6 of the RX90B and the TX90) the 2 pi
    twin nearest ``reference`` (6,) is taken, or the one nearest the middle of the range without a
    reference: a turn of the plate about its normal is free (joint 6), so the arm keeps the
    twin it is already near. Returns Q (N, 8, 6) and valid (N, 8): reachable and inside the
    ranges (with 1e-9 rad tolerance; values that close outside are moved onto the limit).
    """
    limits = np.asarray(joint_limits, dtype=float)
    low, high = limits[:, 0], limits[:, 1]
    target = 0.5 * (low + high) if reference is None else np.asarray(reference, dtype=float)
    # nearest twin; a tie (the wrist-flip twin of q6 lies exactly pi from a reference) goes to
    # the twin below, whatever the last bits of the angles (np.round would let them decide)
    Q = Q + 2.0 * np.pi * np.floor((target - Q) / (2.0 * np.pi) + 0.5 - 1e-9)
    # a twin pushed out of the range by the rounding comes back by one turn where that fits
    Q = np.where((Q > high + 1e-9) & (Q - 2.0 * np.pi >= low - 1e-9), Q - 2.0 * np.pi, Q)
    Q = np.where((Q < low - 1e-9) & (Q + 2.0 * np.pi <= high + 1e-9), Q + 2.0 * np.pi, Q)
    inside = np.all((Q >= low - 1e-9) & (Q <= high + 1e-9), axis=-1)
    return np.clip(Q, low, high), reachable & inside
