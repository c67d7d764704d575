"""Joint trajectories for the controller and the guard that refuses unsafe ones."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ballcatch.planning.quintic import QuinticSegment
from ballcatch.robot import JOINT_NAMES, Robot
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

    Before the first segment it holds the first start state, after the last the final one.
    """

    segments: tuple[QuinticSegment, ...]

    def __post_init__(self) -> None:
        if not self.segments:
            raise ValueError("segments: a joint trajectory needs at least one segment")
        for seg in self.segments:
            if seg.dimension != 6:
                raise ValueError(f"segments: expected 6 joints, got {seg.dimension}")
        for a, b in zip(self.segments, self.segments[1:], strict=False):
            if abs(a.t1 - b.t0) > 1e-12:
                raise ValueError(f"segments: gap between t={a.t1} and t={b.t0}")

    @classmethod
    def hold(cls, q: Array, t0: float = 0.0) -> JointTrajectory:
        """Stay at ``q`` (6,) from t0 on."""
        zero = np.zeros(6)
        return cls((QuinticSegment.between(t0, t0 + 1.0, (q, zero, zero), (q, zero, zero)),))

    @classmethod
    def rest_to_rest(cls, waypoints: Sequence[Array], durations: Sequence[float], t0: float = 0.0):
        """Quintic moves from rest to rest through ``waypoints`` (each (6,)), one per duration."""
        if len(waypoints) != len(durations) + 1:
            raise ValueError("waypoints: need one more waypoint than durations")
        zero = np.zeros(6)
        segments, t = [], float(t0)
        for q_a, q_b, T in zip(waypoints[:-1], waypoints[1:], durations, strict=True):
            segments.append(QuinticSegment.between(t, t + T, (q_a, zero, zero), (q_b, zero, zero)))
            t += T
        return cls(tuple(segments))

    @property
    def t_start(self) -> float:
        return self.segments[0].t0

    @property
    def t_end(self) -> float:
        return self.segments[-1].t1

    def evaluate(self, t: float) -> tuple[Array, Array, Array]:
        """Desired (q, qd, qdd), each (6,), at time t (s)."""
        for seg in self.segments:
            if t <= seg.t1:
                return seg.evaluate(t)
        return self.segments[-1].evaluate(t)

    def sample(self, dt: float) -> tuple[Array, Array, Array, Array]:
        """Times (m,) from t_start to t_end every ``dt`` (end included) and q, qd, qdd (m, 6)."""
        times = np.append(np.arange(self.t_start, self.t_end, dt), self.t_end)
        index = np.searchsorted([s.t1 for s in self.segments], times).clip(
            0, len(self.segments) - 1
        )
        q, qd, qdd = np.empty((3, len(times), 6))
        for i, seg in enumerate(self.segments):
            mask = index == i
            q[mask], qd[mask], qdd[mask] = seg.evaluate(times[mask])
        return times, q, qd, qdd


def check_joint_limits(trajectory: JointTrajectory, robot: Robot, dt: float = 0.001) -> None:
    """Raise `TrajectoryLimitError` at the first sample (every ``dt`` s) outside the joint
    ranges or speed limits of ``robot``."""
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
                first = (k, JOINT_NAMES[j], quantity, float(values[k, j]), float(signed_limit))
    if first is not None:
        k, joint, quantity, value, limit = first
        raise TrajectoryLimitError(joint, float(times[k]), quantity, value, limit)
