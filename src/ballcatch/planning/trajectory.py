"""Plate trajectories in Cartesian space and their joint-space image.

A `PlateTrajectory` is a chain of phases; in each, the plate-centre position follows a
fifth-order polynomial (eq. 9) and the orientation turns about one fixed axis (the paper's
angle/axis form) with the angle on a rest-to-rest quintic, so the plate's angular velocity is
zero at the phase ends. `SampledJointTrajectory` holds the joint angles, rates and
accelerations of such a path at a fine step and interpolates them with quintic Hermite segments,
so the controller can evaluate it at any time.
"""

from __future__ import annotations

import bisect
import functools
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from ballcatch.planning.quintic import QuinticSegment
from ballcatch.robot.kinematics import Array

_UNIT = (np.ones(1), np.zeros(1), np.zeros(1))
_ZERO = (np.zeros(1), np.zeros(1), np.zeros(1))


@dataclass(frozen=True)
class PlatePhase:
    """One phase: position quintic and a turn from ``R_start`` about a fixed axis."""

    position: QuinticSegment
    R_start: Array
    rotvec: Array  # (3,) the whole turn of the phase, axis * angle, world frame
    angle: QuinticSegment  # scalar 0 -> 1 rest to rest

    @property
    def t0(self) -> float:
        return self.position.t0

    @property
    def t1(self) -> float:
        return self.position.t1


def plate_phase(
    t0: float,
    t1: float,
    start: tuple[Array, Array, Array],
    end: tuple[Array, Array, Array],
    R_start: Array,
    R_end: Array,
) -> PlatePhase:
    """A phase from the plate state ``start = (p, v, a)`` and rotation R_start at t0 to ``end``
    and R_end at t1."""
    rotvec = (Rotation.from_matrix(R_end) * Rotation.from_matrix(R_start).inv()).as_rotvec()
    return PlatePhase(
        position=QuinticSegment.between(t0, t1, start, end),
        R_start=np.asarray(R_start, dtype=float),
        rotvec=rotvec,
        angle=QuinticSegment.between(t0, t1, _ZERO, _UNIT),
    )


@dataclass(frozen=True)
class PlateTrajectory:
    """Consecutive plate phases; holds the final pose after the last one."""

    phases: tuple[PlatePhase, ...]

    @property
    def t_start(self) -> float:
        return self.phases[0].t0

    @property
    def t_end(self) -> float:
        return self.phases[-1].t1

    def evaluate(self, times: Array) -> tuple[Array, Array, Array, Array, Array]:
        """Position, velocity, acceleration (N, 3), rotation (N, 3, 3) and angular velocity
        (N, 3) of the plate centre at ``times`` (N,)."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        n = len(times)
        P, V, A = np.empty((3, n, 3))
        R, W = np.empty((n, 3, 3)), np.empty((n, 3))
        ends = [phase.t1 for phase in self.phases]
        index = np.clip(np.searchsorted(ends, times), 0, len(self.phases) - 1)
        for i, phase in enumerate(self.phases):
            mask = index == i
            if not mask.any():
                continue
            t = np.clip(times[mask], phase.t0, phase.t1)
            P[mask], V[mask], A[mask] = phase.position.evaluate(t)
            s, s_dot, _ = phase.angle.evaluate(t)
            turn = Rotation.from_rotvec(s * phase.rotvec)
            R[mask] = (turn * Rotation.from_matrix(phase.R_start)).as_matrix()
            W[mask] = s_dot * phase.rotvec
            after = times[mask] > phase.t1  # beyond the last phase: hold, at rest
            if after.any():
                V[np.flatnonzero(mask)[after]] = 0.0
                A[np.flatnonzero(mask)[after]] = 0.0
                W[np.flatnonzero(mask)[after]] = 0.0
        return P, V, A, R, W


@dataclass(frozen=True)
class SampledJointTrajectory:
    """Joint angles, rates and accelerations at sample times, interpolated with quintic Hermite
    segments (exact at the samples, C2 between them); holds the last sample after the end and
    the first before the start.

    Attributes:
        times: (N,) s, increasing.
        q, qd, qdd: (N, 6).
    """

    times: Array
    q: Array
    qd: Array
    qdd: Array
    # what the last evaluations found: the controller evaluates one segment for several
    # periods in a row (its coefficients are solved once), and the episode's log asks for the
    # reference at the time the controller just did
    _memo: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def t_start(self) -> float:
        return float(self.times[0])

    @property
    def t_end(self) -> float:
        return float(self.times[-1])

    @functools.cached_property
    def _sample_times(self) -> list[float]:
        """``times`` as a list: a bisection of floats costs a tenth of one of the array."""
        return self.times.tolist()

    def evaluate(self, t: float) -> tuple[Array, Array, Array]:
        """Desired (q, qd, qdd), each (n_joints,), at time t (s)."""
        times = self._sample_times
        if t <= times[0]:
            return self.q[0].copy(), np.zeros(self.q.shape[1]), np.zeros(self.q.shape[1])
        if t >= times[-1]:
            return self.q[-1].copy(), np.zeros(self.q.shape[1]), np.zeros(self.q.shape[1])
        last = self._memo.get("state")
        if last is None or last[0] != t:
            state = self._segment(bisect.bisect_right(times, t) - 1).evaluate(t)
            last = (t, state)
            self._memo["state"] = last
        q, qd, qdd = last[1]
        return q.copy(), qd.copy(), qdd.copy()  # (the memo's own stay as they are)

    def _segment(self, k: int) -> QuinticSegment:
        """The quintic Hermite segment from sample k to sample k + 1."""
        last = self._memo.get("segment")
        if last is None or last[0] != k:
            segment = QuinticSegment.between(
                self.times[k],
                self.times[k + 1],
                (self.q[k], self.qd[k], self.qdd[k]),
                (self.q[k + 1], self.qd[k + 1], self.qdd[k + 1]),
            )
            last = (k, segment)
            self._memo["segment"] = last
        return last[1]

    def sample(self, dt: float) -> tuple[Array, Array, Array, Array]:
        """Times from start to end every ``dt`` (end included) and q, qd, qdd (m, n_joints)."""
        times = np.append(np.arange(self.t_start, self.t_end, dt), self.t_end)
        q, qd, qdd = np.empty((3, len(times), self.q.shape[1]))
        for i, t in enumerate(times):
            q[i], qd[i], qdd[i] = self.evaluate(float(t))
        return times, q, qd, qdd
