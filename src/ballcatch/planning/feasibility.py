"""Feasibility of catch trajectories: joint ranges, joint speeds, torques, floor, base keep-out,
the plate clear of the ball between contacts, and the ball kept on the plate while it stops.

Two kinds of check:

* screens (`Feasibility.screen`): many joint quintics at once, sampled coarsely, vectorised,
  to throw out candidates before anything is built (peak joint-speed load and whether they
  stay inside the ranges);
* the full check of a built plan (`Feasibility.check`) every ``check_dt`` (torques every
  ``torque_dt`` from the controller's inverse dynamics), which returns the first violation as a
  `Rejection` value, or None.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ballcatch import kernels
from ballcatch.config import PlanningConfig
from ballcatch.planning.plan import RANGE_TOLERANCE, Limit, Phase, Rejection
from ballcatch.planning.trajectory import SampledJointTrajectory
from ballcatch.robot import DynamicsModel, Robot
from ballcatch.robot.kinematics import Array


@dataclass(frozen=True)
class Screen:
    """What `Feasibility.screen` found per quintic: peak joint-speed load
    max_i |qd_i| / qd_i,max (k,), whether it stays inside the joint ranges (k,), the joint
    (0-5) of the peak load (k,), and the samples: times (k, samples) and q (k, samples, 6)."""

    load: Array
    inside: Array
    joint: Array
    times: Array
    q: Array

    def ok(self, speed_margin: float) -> Array:
        return self.inside & (self.load <= speed_margin)


class Feasibility:
    """The checks of one planning context.

    Args:
        robot: kinematics and limits.
        dynamics: the controller's model (the torque check).
        settings: margins, clearances and sampling.
        ball_radius: r_b, m; plate_radius: m.
        gravity: (3,) m/s^2.
    """

    def __init__(
        self,
        robot: Robot,
        dynamics: DynamicsModel,
        settings: PlanningConfig,
        ball_radius: float,
        plate_radius: float,
        gravity: Array,
    ) -> None:
        self.robot, self.dynamics, self.settings = robot, dynamics, settings
        self.gravity = np.asarray(gravity, dtype=float)
        self.ball_radius, self.plate_radius = ball_radius, plate_radius
        self.speed_limits = settings.speed_margin * robot.velocity_limits
        self.torque_limits = settings.torque_margin * robot.torque_limits

    # ---- screens -------------------------------------------------------------------------
    def screen(
        self,
        t0: Array | float,
        t1: Array | float,
        start: tuple[Array, Array, Array],
        end: tuple[Array, Array, Array],
        samples: int = 16,
    ) -> Screen:
        """Joint quintics from ``start`` to ``end`` (each three (k, 6) arrays, or (6,) for a
        common start) between t0 and t1 ((k,) or scalars), sampled at ``samples`` points."""
        k = len(end[0])
        T = np.broadcast_to(np.asarray(t1, dtype=float) - np.asarray(t0, dtype=float), (k,))
        n = end[0].shape[-1]  # joints
        start = tuple(kernels.dense(np.broadcast_to(x, (k, n))) for x in start)
        end = tuple(kernels.dense(x) for x in end)
        limits = self.robot.joint_limits
        load, joint, inside, q = kernels.quintic_screen(
            kernels.dense(T), *start, *end, limits[:, 0].copy(), limits[:, 1].copy(),
            self.robot.velocity_limits, samples, True,
        )  # fmt: skip
        t0 = np.broadcast_to(np.asarray(t0, dtype=float), (k,))
        times = t0[:, None] + T[:, None] * np.linspace(0.0, 1.0, samples)
        return Screen(load, inside, joint, times, q)

    def screen_clearance(
        self, screen, ball_at, t_from: Array | float, t_contact: Array, settle: float
    ) -> Array:
        """Whether screened quintics (``screen``: sample times (k, S) and q (k, S, 6); ending
        at the contacts t_contact (k,)) keep the plate clear of the flying ball, by the rule
        of `clear_of_ball`; ``ball_at(t, k)`` gives the ball centres (n, 3) at times (n,) for
        quintics k (n,), and t_from is per quintic (k,) or common. (k,)"""
        k, m = screen.times.shape
        t = screen.times
        t_from = np.broadcast_to(np.asarray(t_from, dtype=float), (k,))
        window = (t >= t_from[:, None]) & (t < t_contact[:, None] - 1e-9)
        if not window.any():
            return np.ones(k, dtype=bool)
        P, R = self.robot.fk(screen.q[window])
        which = np.broadcast_to(np.arange(k)[:, None], (k, m))[window]
        tw = t[window]
        margin = self.required_gap(tw, t_from[which], settle, t_contact[which])
        hit = np.zeros((k, m), dtype=bool)
        hit[window] = self.ball_overlap(P, R, ball_at(tw, which), margin)
        return ~hit.any(axis=1)

    def joint_rates(self, Q: Array, twist: Array) -> tuple[Array, Array]:
        """Joint rates (k, 6) that give the plate the twist (k, 6) (linear, angular) in the
        configurations Q (k, 6), and their joint-speed load max_i |qd_i| / qd_i,max (k,); rows
        of a singular configuration are inf."""
        J = self.robot.jacobian(Q)
        Qd, _ = kernels.solve6(J, kernels.dense(twist))
        return Qd, np.max(np.abs(Qd) / self.robot.velocity_limits, axis=1)

    def fastest_joint(self, qd: Array) -> Array:
        """The joint (1-6) nearest its speed limit at the joint rates qd (6,) (or per row of
        (k, 6))."""
        return np.argmax(np.abs(qd) / self.robot.velocity_limits, axis=-1) + 1

    def joint_accelerations(self, Q: Array, Qd: Array, accel: Array | None = None) -> Array:
        """Joint accelerations (k, 6) for the plate acceleration ``accel`` (k, 6) (linear,
        angular; None: none) at the state Q, Qd (k, 6): J^-1 (a - J-dot qd), J-dot qd from a
        central difference of J qd along qd (error about 1e-10 of it)."""
        h = 1e-5
        J = self.robot.jacobian(Q)
        J_plus = self.robot.jacobian(Q + h * Qd)
        J_minus = self.robot.jacobian(Q - h * Qd)
        J_dot = (J_plus - J_minus) / (2 * h)
        rhs = -np.einsum("kij,kj->ki", J_dot, Qd)
        if accel is not None:
            rhs = rhs + accel
        return kernels.solve6(J, kernels.dense(rhs))[0]

    def contact_rates(self, Q: Array, twist: Array, accel: Array | None = None) -> tuple:
        """`joint_rates` and `joint_accelerations` at once: (Qd, Qdd, load), each row of a
        singular configuration inf."""
        Qd, load = self.joint_rates(Q, twist)
        finite = np.all(np.isfinite(Qd), axis=1)
        Qdd = np.full_like(Qd, np.inf)
        if finite.any():
            Qdd[finite] = self.joint_accelerations(
                Q[finite], Qd[finite], None if accel is None else accel[finite]
            )
        return Qd, Qdd, load

    def stop_room(self, Q: Array, Qd: Array, duration: Array | float, margin: float = 0.0) -> Array:
        """Whether each joint state (k, 6) moving at Qd can come to rest within the joint
        ranges, less ``margin`` rad at both ends, in ``duration`` s (a joint decelerating
        evenly travels qd T / 2 more), (k,)."""
        end = Q + 0.5 * Qd * np.asarray(duration, dtype=float).reshape(-1, 1)
        return self.robot.within_joint_limits(end, margin)

    def catch_room(self, Q: Array, Qd: Array, duration: Array | float) -> Array:
        """`stop_room` for catches: the catch poses Q (k, 6) and the rest they stop at, each
        ``range_margin`` from every range end (room left for the balancing), (k,)."""
        m = self.settings.range_margin
        return self.robot.within_joint_limits(Q, m) & self.stop_room(Q, Qd, duration, m)

    # ---- the plate and the ball ------------------------------------------------------------
    def ball_overlap(self, P: Array, R: Array, ball: Array, margin: Array | float) -> Array:
        """Where the ball (centres (m, 3)) is over the plate (poses P (m, 3), R (m, 3, 3)) but
        less than r_b + margin above its surface, or under it: (m,) booleans. A ball beside
        the plate (further than r_p + r_b from its axis) is clear."""
        rel = ball - P
        n = R[:, :, 2]
        height = np.einsum("ij,ij->i", rel, n)
        radial = np.linalg.norm(rel - height[:, None] * n, axis=1)
        over = radial < self.plate_radius + self.ball_radius
        return over & (height < self.ball_radius + np.asarray(margin, dtype=float))

    def required_gap(
        self, t: Array, t_from: Array | float, settle: float, t_contact: Array | float
    ) -> Array:
        """The gap (m) the ball must keep above the plate at times t (m,) before a contact at
        t_contact: ``ball_clearance``, falling as the cube of the time left over the last
        ``clearance_close`` s (a plate that meets the ball with its position, velocity and
        acceleration closes in as the cube of the time), and nothing (1 mm tolerance) in the
        ``settle`` s after t_from, while a ball that has just rebounded is still near."""
        s = self.settings
        left = np.clip((np.asarray(t_contact) - t) / s.clearance_close, 0.0, 1.0)
        need = s.ball_clearance * left**3
        return np.where(t >= t_from + settle, np.maximum(need, -1e-3), -1e-3)

    def clear_of_ball(
        self,
        joints: SampledJointTrajectory,
        ball_position,
        t_from: float,
        t_contact: float,
        strategy: str,
        phase: Phase,
        settle: float = 0.0,
    ) -> Rejection | None:
        """The plate keeps clear of the flying ball (``ball_position``: centres (m, 3) at times
        (m,)) from ``t_from`` to the contact at ``t_contact`` by `required_gap`."""
        times = joints.times
        window = (times >= t_from) & (times < t_contact - 1e-9)
        if not window.any():
            return None
        t = times[window]
        P, R = self.robot.fk(joints.q[window])
        margin = self.required_gap(t, t_from, settle, t_contact)
        hit = self.ball_overlap(P, R, ball_position(t), margin)
        if hit.any():
            i = int(np.argmax(hit))
            return Rejection(strategy, Limit.HITS_BALL, phase, t=float(t[i]))
        return None

    def ball_kept(
        self,
        samples_t: Array,
        q: Array,
        qd: Array,
        strategy: str,
        settle: float = 0.02,
    ) -> Rejection | None:
        """While the plate stops with the ball (joint samples (m,), (m, 6)), the ball stays
        pressed on it: the contact force the ball needs to move with the plate, m (a_p - g),
        pushes into the plate by at least ``min_press`` g and stays inside the friction cone
        (``press_friction``); a_p from the plate-centre velocity by differences. The first
        ``settle`` s are left out: a matched catch meets the ball with its acceleration, so
        the force grows from zero at the contact."""
        s = self.settings
        if len(samples_t) < 3:
            return None
        J = self.robot.jacobian(q)
        V = np.einsum("kij,kj->ki", J[:, :3], qd)
        A = np.gradient(V, samples_t, axis=0)
        n = self.robot.fk(q)[1][:, :, 2]
        g_size = float(np.linalg.norm(self.gravity))
        f = A - self.gravity  # the specific contact force on the ball
        normal = np.einsum("ij,ij->i", f, n)
        tangential = np.linalg.norm(f - normal[:, None] * n, axis=1)
        bad = (normal < s.min_press * g_size) | (tangential > s.press_friction * normal)
        bad &= samples_t >= samples_t[0] + settle
        if bad.any():
            i = int(np.argmax(bad))
            return Rejection(
                strategy, Limit.NOT_PRESSED, Phase.STOP, t=float(samples_t[i]),
                value=float(normal[i]), bound=float(s.min_press * g_size),
            )  # fmt: skip
        return None

    # ---- the full check ------------------------------------------------------------------
    def check(
        self, joints: SampledJointTrajectory, strategy: str, phases: list[tuple[float, Phase]]
    ) -> Rejection | None:
        """The first violation of a joint trajectory, or None (`check_margin` without the
        margin)."""
        rejection, _ = self.check_margin(joints, strategy, phases)
        return rejection

    def check_margin(
        self, joints: SampledJointTrajectory, strategy: str, phases: list[tuple[float, Phase]]
    ) -> tuple[Rejection | None, float]:
        """The first violation of a joint trajectory (or None) and its margin: the smallest
        fraction of a joint's speed or torque limit it leaves unused (1 - the peak load).

        ``phases`` maps times to phases for the rejection: ``[(t_start, APPROACH), (t_1,
        TRANSFER), ...]``, each phase running from its time to the next one's.
        """
        s, robot = self.settings, self.robot
        times, Q, Qd, Qdd = joints.times, joints.q, joints.qd, joints.qdd

        def phase_at(t: float) -> Phase:
            current = phases[0][1] if phases else Phase.PLAN
            for t0, phase in phases:
                if t >= t0 - 1e-12:
                    current = phase
            return current

        def reject(limit: Limit, i: int, joint=None, value=None, bound=None):
            t = float(times[i])
            return Rejection(strategy, limit, phase_at(t), joint, t, value, bound), -1.0

        low, high = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
        outside = (Q < low - 1e-9) | (Q > high + 1e-9)
        if outside.any():
            i, j = np.argwhere(outside)[0]
            bound = high[j] if Q[i, j] > high[j] else low[j]
            return reject(Limit.JOINT_RANGE, i, int(j) + 1, float(Q[i, j]), float(bound))
        # from the catch on (the stop and the rest), room for the balancing at every range end
        catch = [t for t, phase in phases if phase == Phase.STOP]
        if catch and s.range_margin > 0.0:
            rows = np.flatnonzero(times >= catch[-1] - 1e-9)
            m = s.range_margin
            near = (Q[rows] < low + m - RANGE_TOLERANCE) | (Q[rows] > high - m + RANGE_TOLERANCE)
            if near.any():
                k, j = np.argwhere(near)[0]
                i = int(rows[k])
                bound = high[j] - m if Q[i, j] > high[j] - m else low[j] + m
                return reject(Limit.RANGE_MARGIN, i, int(j) + 1, float(Q[i, j]), float(bound))
        speed_load = np.abs(Qd) / robot.velocity_limits
        too_fast = np.abs(Qd) > self.speed_limits
        if too_fast.any():
            i, j = np.argwhere(too_fast)[0]
            return reject(
                Limit.JOINT_SPEED, i, int(j) + 1, float(abs(Qd[i, j])),
                float(robot.velocity_limits[j]),
            )  # fmt: skip
        P, R = robot.fk(Q)
        lowest_rim = P[:, 2] - self.plate_radius * np.sqrt(np.clip(1.0 - R[:, 2, 2] ** 2, 0, 1))
        if (lowest_rim < s.floor_clearance).any():
            i = int(np.argmax(lowest_rim < s.floor_clearance))
            return reject(Limit.FLOOR, i, None, float(lowest_rim[i]), s.floor_clearance)
        arm = self._arm_contacts(times, phases)
        if len(arm):
            centres = P[arm] + self.ball_radius * R[arm, :, 2]
            gap = robot.volume.clearance(Q[arm], centres) - self.ball_radius
            if (gap < s.arm_clearance).any():
                k = int(np.argmax(gap < s.arm_clearance))
                return reject(Limit.ARM, int(arm[k]), None, float(gap[k]), s.arm_clearance)
        wrist = robot.wrist_points(Q)
        for points in (P, wrist):
            near = (np.hypot(points[:, 0], points[:, 1]) < s.base_keep_out) & (
                points[:, 2] < s.base_height
            )
            if near.any():
                i = int(np.argmax(near))
                return reject(Limit.BASE, i, None, float(np.hypot(*points[i, :2])), s.base_keep_out)
        rows = self._torque_samples(times)
        inverse = self.dynamics.inverse_dynamics
        tau = np.abs(np.array([inverse(Q[i], Qd[i], Qdd[i]) for i in rows]))
        over = tau > self.torque_limits
        if over.any():
            m = int(np.argmax(over.any(axis=1)))
            j = int(np.argmax(tau[m] / self.torque_limits))
            return reject(
                Limit.TORQUE, rows[m], j + 1, float(tau[m, j]), float(robot.torque_limits[j])
            )
        torque_load = float(np.max(tau / robot.torque_limits)) if len(tau) else 0.0
        return None, 1.0 - max(float(speed_load.max()), torque_load)

    @staticmethod
    def _arm_contacts(times: Array, phases: list[tuple[float, Phase]]) -> Array:
        """Samples where the ball is on the plate: the start of every transfer after a rebound
        and of the stop (the contacts), and the last sample (at rest with the ball)."""
        starts = [t for t, phase in phases if phase in (Phase.TRANSFER, Phase.STOP)
                  and t > times[0] + 1e-9]  # fmt: skip
        if not starts or len(times) == 0:
            return np.zeros(0, dtype=int)
        rows = {int(np.argmin(np.abs(times - t))) for t in starts} | {len(times) - 1}
        return np.array(sorted(rows))

    def _torque_samples(self, times: Array) -> range:
        stride = max(1, round(self.settings.torque_dt / self.settings.check_dt))
        return range(0, len(times), stride)
