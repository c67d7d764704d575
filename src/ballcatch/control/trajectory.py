"""Joint trajectories for the controller and the guard that refuses unsafe ones."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ballcatch.planning.quintic import QuinticSegment
from ballcatch.robot import Robot
from ballcatch.robot.kinematics import Array


class TrajectoryLimitError(ValueError):
    """A commanded trajectory leaves the joint ranges or speed limits.

    Attributes:
        joint: the joint's name, e.g. ``"joint3"``.
        t: time of the first violation, s.
        quantity: ``"position"`` or ``"velocity"``.
        value: the commanded value there (rad or rad/s).
        limit: the limit it exceeds.
    """

    def __init__(self, joint: str, t: float, quantity: str, value: float, limit: float) -> None:
        unit = "rad" if quantity == "position" else "rad/s"
        super().__init__(
            f"{joint}: commanded {quantity} {value:.4f} {unit} at t={t:.3f} s exceeds "
            f"the limit {limit:.4f} {unit}"
        )
        self.joint, self.t, self.quantity, self.value, self.limit = joint, t, quantity, value, limit


@dataclass(frozen=True)
class JointTrajectory:
    """Consecutive quintic segments in joint space, q_d(t), qd_d(t), qdd_d(t).

    The segments join without gaps and without jumps in position, velocity or acceleration.
    Before the first segment the trajectory holds its start position at rest, after the last its
    end position at rest (`check_joint_limits` refuses a trajectory that does not end at rest).
    """

    segments: tuple[QuinticSegment, ...]

    def __post_init__(self) -> None:
        if not self.segments:
            raise ValueError("segments: a joint trajectory needs at least one segment")
        n = self.segments[0].dimension
        for seg in self.segments:
            if seg.dimension != n:
                raise ValueError(f"segments: expected {n} joints, got {seg.dimension}")
            if not (np.all(np.isfinite(seg.coefficients)) and np.isfinite([seg.t0, seg.t1]).all()):
                raise ValueError(f"segments: non-finite values in the segment at t={seg.t0}")
        for a, b in zip(self.segments, self.segments[1:], strict=False):
            if abs(a.t1 - b.t0) > 1e-12:
                raise ValueError(f"segments: gap between t={a.t1} and t={b.t0}")
            for name, end, start in zip(
                ("position", "velocity", "acceleration"),
                a.evaluate(a.t1),
                b.evaluate(b.t0),
                strict=True,
            ):
                if np.max(np.abs(end - start)) > 1e-9 * (1.0 + np.max(np.abs(end))):
                    raise ValueError(f"segments: {name} jumps at t={b.t0:.4f} s")

    @classmethod
    def hold(cls, q: Array, t0: float = 0.0) -> JointTrajectory:
        """Stay at ``q`` (n_joints,) from t0 on."""
        zero = np.zeros(len(q))
        return cls((QuinticSegment.between(t0, t0 + 1.0, (q, zero, zero), (q, zero, zero)),))

    @classmethod
    def rest_to_rest(cls, waypoints: Sequence[Array], durations: Sequence[float], t0: float = 0.0):
        """Quintic moves from rest to rest through ``waypoints`` (each (n_joints,)), one per
        duration."""
        if len(waypoints) != len(durations) + 1:
            raise ValueError("waypoints: need one more waypoint than durations")
        zero = np.zeros(len(waypoints[0]))
        segments, t = [], float(t0)
        for q_a, q_b, T in zip(waypoints[:-1], waypoints[1:], durations, strict=True):
            segments.append(QuinticSegment.between(t, t + T, (q_a, zero, zero), (q_b, zero, zero)))
            t += T
        return cls(tuple(segments))

    @property
    def n_joints(self) -> int:
        """How many joints the trajectory moves."""
        return self.segments[0].dimension

    @property
    def t_start(self) -> float:
        return self.segments[0].t0

    @property
    def t_end(self) -> float:
        return self.segments[-1].t1

    def evaluate(self, t: float) -> tuple[Array, Array, Array]:
        """Desired (q, qd, qdd), each (n_joints,), at time t (s)."""
        if t < self.t_start:
            n = self.n_joints
            return self.segments[0].coefficients[0].copy(), np.zeros(n), np.zeros(n)
        for seg in self.segments:
            if t <= seg.t1:
                return seg.evaluate(t)
        q_end = self.segments[-1].evaluate(self.t_end)[0]
        return q_end, np.zeros(self.n_joints), np.zeros(self.n_joints)

    def sample(self, dt: float) -> tuple[Array, Array, Array, Array]:
        """Times (m,) from t_start to t_end every ``dt`` (end included) and q, qd, qdd
        (m, n_joints)."""
        times = np.append(np.arange(self.t_start, self.t_end, dt), self.t_end)
        index = np.searchsorted([s.t1 for s in self.segments], times).clip(
            0, len(self.segments) - 1
        )
        q, qd, qdd = np.empty((3, len(times), self.n_joints))
        for i, seg in enumerate(self.segments):
            mask = index == i
            q[mask], qd[mask], qdd[mask] = seg.evaluate(times[mask])
        return times, q, qd, qdd


class TrajectoryStartError(ValueError):
    """A commanded trajectory does not start where the robot is."""


def check_joint_limits(
    trajectory: JointTrajectory,
    robot: Robot,
    dt: float = 0.001,
    q_now: Array | None = None,
    start_tolerance: float = 0.05,
) -> None:
    """Refuse a trajectory before anything moves.

    Raises `TrajectoryLimitError` at the first sample (every ``dt`` s) outside the joint ranges
    or speed limits of ``robot``; `TrajectoryStartError` if it does not end at rest, or, given
    the current joint angles ``q_now`` (n_joints,), if it starts more than ``start_tolerance``
    rad away from them on any joint; ValueError if it moves another number of joints than
    ``robot`` has.
    """
    if trajectory.n_joints != robot.n_joints:
        raise ValueError(
            f"trajectory: moves {trajectory.n_joints} joints, robot {robot.name!r} has "
            f"{robot.n_joints}"
        )
    _, qd_end, qdd_end = trajectory.segments[-1].evaluate(trajectory.t_end)
    if np.max(np.abs(qd_end)) > 1e-9 or np.max(np.abs(qdd_end)) > 1e-9:
        raise TrajectoryStartError(
            f"the trajectory must end at rest (at t={trajectory.t_end:.3f} s: "
            f"|qd| up to {np.max(np.abs(qd_end)):.3g} rad/s, |qdd| up to "
            f"{np.max(np.abs(qdd_end)):.3g} rad/s^2)"
        )
    if q_now is not None:
        gap = np.abs(trajectory.segments[0].coefficients[0] - np.asarray(q_now, dtype=float))
        if not np.all(gap <= start_tolerance):
            j = int(np.nanargmax(np.where(np.isfinite(gap), gap, np.inf)))
            raise TrajectoryStartError(
                f"{robot.joint_names[j]}: the trajectory starts {gap[j]:.4f} rad from the current "
                f"joint angle (tolerance {start_tolerance} rad)"
            )
    times, q, qd, _ = trajectory.sample(dt)
    lower, upper = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    checks = (
        ("position", q < lower - 1e-12, q, lower),
        ("position", q > upper + 1e-12, q, upper),
        ("velocity", np.abs(qd) > robot.velocity_limits + 1e-12, qd, robot.velocity_limits),
    )
    first = None
    for quantity, bad, values, limit in checks:
        if bad.any():
            k, j = np.argwhere(bad)[0]
            if first is None or k < first[0]:
                signed_limit = (
                    limit[j] if quantity == "position" else np.copysign(limit[j], values[k, j])
                )
                first = (
                    k,
                    robot.joint_names[j],
                    quantity,
                    float(values[k, j]),
                    float(signed_limit),
                )
    if first is not None:
        k, joint, quantity, value, limit = first
        raise TrajectoryLimitError(joint, float(times[k]), quantity, value, limit)
