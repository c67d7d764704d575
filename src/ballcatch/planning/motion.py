"""Pieces of a plan's joint trajectory: sampled joint quintics (eq. 9 in joint space), the stop
after the catch (eq. 7-8, in Cartesian space or shaped by the joints), and joining them.

Every piece is a `JointSamples` (times and q, qd, qdd at them, every ``dt``), the form the
feasibility check reads and `SampledJointTrajectory` interpolates for the controller.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ballcatch import kernels
from ballcatch.planning.quintic import QuinticSegment
from ballcatch.planning.trajectory import SampledJointTrajectory
from ballcatch.robot import Robot
from ballcatch.robot.kinematics import Array

UP = np.array([0.0, 0.0, 1.0])


class JointSamples(NamedTuple):
    """Joint states at sample times: times (m,) s, q, qd, qdd (m, 6)."""

    times: Array
    q: Array
    qd: Array
    qdd: Array


def rotation_about(rotvec: Array) -> Array:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) (axis times angle, rad), by
    Rodrigues' formula."""
    rotvec = np.asarray(rotvec, dtype=float)
    angle = np.linalg.norm(rotvec, axis=-1)[..., None, None]
    small = angle < 1e-12
    k = rotvec / np.where(small[..., 0], 1.0, angle[..., 0])
    K = np.zeros((*rotvec.shape[:-1], 3, 3))
    K[..., 0, 1], K[..., 0, 2] = -k[..., 2], k[..., 1]
    K[..., 1, 0], K[..., 1, 2] = k[..., 2], -k[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -k[..., 1], k[..., 0]
    R = np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)
    return np.where(small, np.eye(3), R)


def minimal_turn(z_from: Array, z_to: Array, fallback_axis: Array) -> Array:
    """The rotation vector (3,) of the smallest rotation that takes the unit vector z_from
    onto z_to; half a turn about ``fallback_axis`` when they are opposite."""
    n = z_to / np.linalg.norm(z_to)
    axis = np.cross(z_from, n)
    s, c = float(np.linalg.norm(axis)), float(z_from @ n)
    if s < 1e-12:
        return np.zeros(3) if c > 0 else np.pi * np.asarray(fallback_axis, dtype=float)
    return axis / s * np.arctan2(s, c)


def align(R: Array, normal: Array) -> Array:
    """R turned by the smallest rotation that takes its z axis onto ``normal`` (3,): a round
    plate's turn about its normal is free, and the least turn keeps joint 6 where it is."""
    return rotation_about(minimal_turn(R[:, 2], normal, R[:, 0])) @ R


def align_many(R: Array, normals: Array) -> Array:
    """`align` for many normals (N, 3) from one rotation R (3, 3) or one each (N, 3, 3):
    (N, 3, 3)."""
    z = R[..., :, 2]
    x = R[..., :, 0]
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    axis = np.cross(z, n)
    s = np.linalg.norm(axis, axis=1)
    c = np.sum(n * z, axis=-1)
    angle = np.arctan2(s, c)
    safe = s > 1e-12
    rotvec = np.zeros_like(n)
    rotvec[safe] = axis[safe] / s[safe, None] * angle[safe, None]
    flipped = ~safe & (c < 0)
    rotvec[flipped] = np.pi * np.broadcast_to(x, n.shape)[flipped]
    return rotation_about(rotvec) @ R


def joint_quintic(
    t_from: float, t0: float, t1: float, start: tuple, end: tuple, dt: float
) -> JointSamples:
    """A quintic per joint from ``start = (q, qd, qdd)`` at t0 to ``end`` at t1, sampled every
    ``dt`` from t_from (holding the start state before t0 when t_from < t0; t1 excluded)."""
    times = np.arange(t_from, t1 - 1e-9, dt)
    q, qd, qdd = QuinticSegment.between(t0, t1, start, end).evaluate(times)
    return JointSamples(times, q, qd, qdd)


def join(*pieces: JointSamples) -> SampledJointTrajectory:
    """One trajectory from consecutive pieces (each ends where the next begins, excluded)."""
    return SampledJointTrajectory(*(np.concatenate(parts) for parts in zip(*pieces, strict=True)))


def _stop_times(t_c: float, t_end: float, dt: float) -> Array:
    times = np.arange(t_c, t_end, dt)
    times = np.append(times, t_end) if t_end - times[-1] > 1e-9 else times
    return times if len(times) >= 3 else np.linspace(t_c, t_end, 3)


def stop_deceleration(speed: Array | float, deceleration: float, min_stop_time: float) -> Array:
    """|a_e| of the stop from ``speed`` (m/s): ``deceleration``, lowered so that the stop lasts
    at least ``min_stop_time`` s."""
    speed = np.asarray(speed, dtype=float)
    if min_stop_time <= 0.0:
        return np.full_like(speed, deceleration)
    return np.minimum(deceleration, np.maximum(speed, 1e-9) / min_stop_time)


def stop_point(p_c: Array, v_c: Array, deceleration: float) -> tuple[float, Array]:
    """Eq. (7)-(8): the time the plate needs to stop from v_c (3,) at |a_e| and where it stops,
    as ``(duration, p_d)``."""
    speed = float(np.linalg.norm(v_c))
    duration = speed / deceleration
    a_stop = -deceleration * v_c / speed
    return duration, p_c + v_c * duration + 0.5 * a_stop * duration**2


def cartesian_stop(
    robot: Robot,
    q_c: Array,
    qdd_c: Array,
    t_c: float,
    contact: tuple[Array, Array, Array],
    R_c: Array,
    deceleration: float,
    level_time: float | None,
    dt: float,
) -> JointSamples | str:
    """The paper's stop after the catch (eq. 7-8) in joint space, or why it cannot be mapped.

    The plate centre follows a quintic from the contact state ``contact = (p, v, a)`` at t_c to
    rest at the eq. (8) point by t_d = t_c + |v| / |a_e| (eq. 7). With ``level_time`` the plate
    turns from R_c to level (the smallest turn, rest to rest about one axis) over
    max(level_time, t_d - t_c), so that the ball comes to lie on a level plate; with None it
    keeps R_c. Mapped to the joints on the branch of q_c by the path IK; the samples end when
    the plate is at rest and level (t_d is one of them: eq. 8 holds exactly there).
    """
    zero = np.zeros(3)
    duration, p_d = stop_point(contact[0], contact[1], deceleration)
    t_d = t_c + duration
    position = QuinticSegment.between(t_c, t_d, contact, (p_d, zero, zero))
    turn = minimal_turn(R_c[:, 2], UP, R_c[:, 0]) if level_time is not None else np.zeros(3)
    t_end = max(t_d, t_c + level_time) if level_time is not None else t_d
    angle = QuinticSegment.between(t_c, t_end, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    times = _stop_times(t_c, t_end, dt)
    times = np.union1d(times[np.abs(times - t_d) > 1e-4], [t_d])
    P, V, _ = position.evaluate(times)  # holds p_d at rest after t_d
    s, s_dot, _ = angle.evaluate(times)
    R = rotation_about(s * turn) @ R_c
    W = s_dot * turn
    q, reachable = robot.follow_path(q_c, P, R)
    if not reachable.all():
        return f"unreachable at t={times[np.argmin(reachable)]:.3f} s"
    twist = np.concatenate([V, W], axis=1)
    qd, singular = kernels.solve6(robot.jacobian(q), kernels.dense(twist))
    if singular.any():
        return "singular"
    qd[-1] = 0.0
    qdd = np.gradient(qd, times, axis=0)
    qdd[0] = qdd_c
    qdd[-1] = 0.0
    return JointSamples(times, q, qd, qdd)


def joint_stop(
    robot: Robot,
    q_c: Array,
    qd_c: Array,
    qdd_c: Array,
    t_c: float,
    duration: float,
    dt: float,
) -> JointSamples | str:
    """A stop shaped by the joints: one quintic per joint from the contact state to rest at a
    level plate, over ``duration`` s.

    The end pose is the plate level at the point where a constant deceleration of the contact
    velocity would stop it (p_c + v_c T / 2), on the branch of q_c; each joint then takes its
    own path there, which keeps the joints inside their ranges and speeds where a straight
    Cartesian stop would not. Whether the ball stays pressed on the plate along it is checked
    by the caller (`Feasibility.ball_kept`).
    """
    p_c, R_c = robot.fk(q_c)
    v_c = (robot.jacobian(q_c) @ qd_c)[:3]
    p_end = p_c + 0.5 * v_c * duration
    q_end, reachable = robot.follow_path(q_c, p_end[None], align(R_c, UP)[None])
    if not reachable.all():
        return "unreachable"
    zero = np.zeros_like(q_c)
    segment = QuinticSegment.between(
        t_c, t_c + duration, (q_c, qd_c, qdd_c), (q_end[0], zero, zero)
    )
    times = _stop_times(t_c, t_c + duration, dt)
    q, qd, qdd = segment.evaluate(times)
    return JointSamples(times, q, qd, qdd)
