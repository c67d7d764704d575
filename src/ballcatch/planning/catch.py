"""The catch planner (paper III-C.2): candidates, the direct catch, feasibility, the plan.

Status (2026-12-12): work in progress. The pieces below are built and tested (candidates from
the tables, the contact constraints of eq. 6-8 and 10, the feasibility checks), but on throws
of the paper-like distribution the planner finds no feasible plan yet: matching the ball's
velocity at contact needs joint rates beyond the RX90's limits, and the joint-space quintics
overshoot joint ranges. docs/planning.md has the diagnosis.

From a ball prediction and the robot's current state:

1. Candidates: the predicted ball positions inside the catch region, each with the plate pose
   of a direct catch there (eq. 6), scored by w_j + w_d from the look-up table; the 10 best
   (at least ``candidate_spacing`` apart in time) are tried in order.
2. Direct catch: at the contact time t_c the plate centre is the ball centre plus r_b along the
   ball's velocity, moving with the ball's velocity and acceleration, its normal opposite the
   velocity (eq. 6); it then decelerates along the contact velocity at |a_e| = 30 m/s^2 until
   t_d = t_c + |v_b| / |a_e| (eq. 7) and stops there (eq. 8). Both phases are quintics (eq. 9):
   the approach in joint space (see `CatchPlanner.direct_trajectory` for why), the stop in
   Cartesian space with the orientation of the contact.
3. Feasibility: the joint trajectory sampled every ``check_dt`` is checked for reachability,
   joint ranges, joint speeds, floor clearance, the base's keep-out zone and (every
   ``torque_dt``) the torque limits with the controller's inverse dynamics; the first violation
   is recorded with its time.
4. Indirect catch, if no direct one is feasible (eq. 10): the plate waits at rest, tilted so
   that under A1 and A2 the ball rebounds straight up; it then moves under the ball, level, and
   meets it at the impact height on its way down (t_c from the rebound speed c_r |v|), with the
   ball's vertical velocity, and stops as in a direct catch. Three quintic phases.
5. The result is a `CatchPlan`: strategy (``direct``, ``indirect``, ``none``), contact times,
   the catch point, the joint trajectory and the diagnostics of every candidate. ``none``
   leaves the robot where it is.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ballcatch.estimation.impact import vertical_rebound_normal
from ballcatch.estimation.prediction import BallPrediction
from ballcatch.planning.lut import ManipulabilityTable
from ballcatch.planning.measures import ManipulabilityModel
from ballcatch.planning.quintic import QuinticSegment
from ballcatch.planning.trajectory import (
    PlateTrajectory,
    SampledJointTrajectory,
    plate_phase,
)
from ballcatch.robot import DynamicsModel, Robot
from ballcatch.robot.kinematics import Array, follow_path


@dataclass(frozen=True)
class PlannerSettings:
    """Parameters of the catch planner.

    Attributes:
        deceleration: |a_e| after a direct catch, m/s^2 (paper: 30).
        candidates: how many of the best-scored catch points are tried (paper: 10).
        candidate_spacing: least time between two candidates, s.
        candidate_step: sampling of the predicted trajectory for candidates, s.
        min_lead_time: least time from planning to contact, s.
        horizon: how far ahead candidates are looked for, s.
        check_dt: sampling of the kinematic checks, s; torque_dt: of the torque check, s.
        torque_margin: fraction of the torque limits a plan may use.
        speed_margin: fraction of the joint speed limits a plan may use.
        floor_clearance: least height of the plate's lowest rim point, m.
        base_keep_out: radius around the base axis that the plate centre and the wrist centre
            must stay out of below ``base_height``, m.
        second_contact_speed: the rebounding ball's downward speed at the second contact of an
            indirect catch, m/s (the plate meets it shortly after the top of its rebound).
    """

    deceleration: float = 30.0
    candidates: int = 10
    candidate_spacing: float = 0.02
    candidate_step: float = 0.005
    min_lead_time: float = 0.1
    horizon: float = 1.2
    check_dt: float = 0.002
    torque_dt: float = 0.01
    torque_margin: float = 0.9
    speed_margin: float = 1.0
    floor_clearance: float = 0.05
    base_keep_out: float = 0.25
    base_height: float = 0.6
    plate_radius: float = 0.17
    second_contact_speed: float = 1.0


@dataclass(frozen=True)
class RobotState:
    """The robot as the planner starts from it: time t (s), joints q (6,) and qd (6,)."""

    t: float
    q: Array
    qd: Array


@dataclass(frozen=True)
class Candidate:
    """One catch point tried: contact time, plate pose there, score, and the outcome."""

    t_c: float
    p_plate: Array
    normal: Array
    score: float
    feasible: bool = False
    reason: str = "not tried"


@dataclass(frozen=True)
class CatchPlan:
    """The planner's decision.

    Attributes:
        strategy: ``direct``, ``indirect`` or ``none``.
        t_plan: when the plan was made (its trajectories start there), s.
        t_r, rebound_point, rebound_normal: the first contact of an indirect catch (plate at
            rest there, eq. 10).
        t_c, t_d: (second) contact and stop times, s (None for ``none``).
        catch_point: (3,) plate centre at contact, m; normal: (3,) plate normal there.
        joints: the joint trajectory for the controller (the plate's follows by `plate_state`).
        candidates: every candidate, in the order tried, with its score and outcome.
    """

    strategy: str
    t_plan: float
    t_r: float | None = None
    rebound_point: Array | None = None
    rebound_normal: Array | None = None
    t_c: float | None = None
    t_d: float | None = None
    catch_point: Array | None = None
    normal: Array | None = None
    joints: SampledJointTrajectory | None = None
    candidates: tuple[Candidate, ...] = field(default_factory=tuple)


def _align(R: Array, normal: Array) -> Array:
    """R turned by the smallest rotation that takes its z axis onto ``normal``."""
    from scipy.spatial.transform import Rotation

    z, n = R[:, 2], normal / np.linalg.norm(normal)
    axis = np.cross(z, n)
    s, c = np.linalg.norm(axis), float(z @ n)
    if s < 1e-12:
        if c > 0:
            return R.copy()
        axis = R[:, 0]  # half a turn about the plate's x axis
        return Rotation.from_rotvec(np.pi * axis).as_matrix() @ R
    return Rotation.from_rotvec(axis / s * math.atan2(s, c)).as_matrix() @ R


class CatchPlanner:
    """Plans a catch for a ball prediction (see the module docstring).

    Args:
        robot: kinematics and limits.
        table: the w_j + w_d look-up table.
        dynamics: the controller's model for the torque check.
        ball_radius: r_b, m.
        restitution: c_r of the ball on the plate (A2), for the indirect catch.
        settings: the planner's parameters.
    """

    def __init__(
        self,
        robot: Robot,
        table: ManipulabilityTable,
        dynamics: DynamicsModel,
        ball_radius: float,
        restitution: float = 0.8,
        settings: PlannerSettings | None = None,
    ) -> None:
        self.robot, self.table, self.dynamics = robot, table, dynamics
        self.ball_radius = ball_radius
        self.restitution = restitution
        self.settings = settings or PlannerSettings()
        self.table_model = ManipulabilityModel(robot, dynamics, wd_max=table.wd_max)
        xs, ys, zs, _ = table.grid.axes()
        self.region = (np.array([xs[0], ys[0], zs[0]]), np.array([xs[-1], ys[-1], zs[-1]]))

    # ---- candidates ------------------------------------------------------------------------
    def candidates(self, prediction: BallPrediction, t_now: float) -> list[Candidate]:
        """The best-scored direct-catch points along the prediction (eq. 6), best first."""
        times = self._candidate_times(prediction, t_now)
        p_ball, v_ball, _ = prediction.state(times)
        direction = v_ball / np.linalg.norm(v_ball, axis=1, keepdims=True)
        return self._best(times, p_ball + self.ball_radius * direction, -direction)

    def _candidate_times(self, prediction: BallPrediction, t_now: float) -> Array:
        """Times (s) at which candidates are looked for: every ``candidate_step`` from
        ``min_lead_time`` after now over the ``horizon``, within what the prediction covers."""
        s = self.settings
        t0 = t_now + s.min_lead_time
        times = np.arange(t0, t0 + s.horizon, s.candidate_step)
        horizon = getattr(prediction, "horizon", None)  # a drag prediction covers a horizon
        return times if horizon is None else times[times <= prediction.t0 + horizon]

    def _best(self, times: Array, p_plate: Array, normals: Array) -> list[Candidate]:
        """The ``candidates`` best-scored plate poses inside the catch region, at least
        ``candidate_spacing`` apart in time."""
        s = self.settings
        inside = np.all((p_plate >= self.region[0]) & (p_plate <= self.region[1]), axis=1)
        if not inside.any():
            return []
        scores = np.zeros(len(times))
        scores[inside] = self.table.lookup(p_plate[inside], normals[inside])
        chosen: list[int] = []
        for i in np.argsort(-scores):
            if scores[i] <= 0.0 or len(chosen) == s.candidates:
                break
            if all(abs(times[i] - times[j]) >= s.candidate_spacing for j in chosen):
                chosen.append(int(i))
        return [
            Candidate(float(times[i]), p_plate[i], normals[i], float(scores[i])) for i in chosen
        ]

    # ---- the direct catch --------------------------------------------------------------------
    def contact_state(
        self, prediction: BallPrediction, t_c: float
    ) -> tuple[Array, Array, Array, Array, float, Array]:
        """Plate centre, velocity, acceleration and normal at contact (eq. 6), the stop time t_d
        (eq. 7) and the stop position (eq. 8)."""
        p_b, v_b, a_b = (x[0] for x in prediction.state(np.array([t_c])))
        speed = float(np.linalg.norm(v_b))
        direction = v_b / speed
        p_c = p_b + self.ball_radius * direction  # eq. (6)
        t_d = t_c + speed / self.settings.deceleration  # eq. (7)
        a_stop = -self.settings.deceleration * direction
        p_d = p_c + v_b * (t_d - t_c) + 0.5 * a_stop * (t_d - t_c) ** 2  # eq. (8)
        return p_c, v_b, a_b, -direction, t_d, p_d

    def _best_solution(
        self, p: Array, R: Array, q_near: Array, velocity: Array | None = None
    ) -> Array | None:
        """The IK solution of (p, R) with the best w_j + w_d (nearest ``q_near`` on a tie).

        With a plate ``velocity`` (3,) to reach there, the solutions that move the plate at it
        within the joint speed limits come first, the least loaded first: a contact that
        matches a 4 m/s ball leaves the arm little choice, and the w_j + w_d ranking alone
        picks poses whose joints cannot move that fast.
        """
        solutions = self.robot.ik(p, R)
        if not solutions:
            return None
        Q = np.array(solutions)
        score = self.table_model.wj(Q) + np.array([self.table_model.wd(q) for q in Q])
        score -= 1e-3 * np.linalg.norm(Q - q_near, axis=1)
        if velocity is not None:
            twist = np.concatenate([velocity, np.zeros(3)])
            rates = np.linalg.solve(
                self.robot.jacobian(Q), np.broadcast_to(twist, (len(Q), 6))[..., None]
            )[..., 0]
            load = np.max(np.abs(rates) / self.robot.velocity_limits, axis=1)
            score = np.where(load <= 1.0, 10.0 - load, -load) + 1e-3 * score
        return Q[int(np.argmax(score))]

    def _joint_rates(self, q: Array, v: Array, a: Array) -> tuple[Array, Array]:
        """Joint rates and accelerations that move the plate centre at v, a (3,) without
        turning it."""
        J = self.robot.jacobian(q)
        zero = np.zeros(3)
        qd = np.linalg.solve(J, np.concatenate([v, zero]))
        h = 1e-5
        J_dot = (self.robot.jacobian(q + h * qd) - self.robot.jacobian(q - h * qd)) / (2 * h)
        qdd = np.linalg.solve(J, np.concatenate([a, zero]) - J_dot @ qd)
        return qd, qdd

    def _joint_segment(self, t0: float, t1: float, start: tuple, end: tuple) -> tuple:
        """A quintic per joint from ``start = (q, qd, qdd)`` at t0 to ``end`` at t1, sampled
        every ``check_dt`` (t1 excluded)."""
        times = np.arange(t0, t1, self.settings.check_dt)
        q, qd, qdd = QuinticSegment.between(t0, t1, start, end).evaluate(times)
        return times, q, qd, qdd

    def _stop_segment(
        self,
        q_c: Array,
        t_c: float,
        t_d: float,
        p_c: Array,
        v_c: Array,
        a_c: Array,
        p_d: Array,
        R_c: Array,
    ) -> tuple | str:
        """The deceleration after contact (eq. 8): a Cartesian quintic at the contact
        orientation, mapped to the joints on the branch of q_c; or why it fails."""
        zero = np.zeros(3)
        stop = PlateTrajectory(
            (plate_phase(t_c, t_d, (p_c, v_c, a_c), (p_d, zero, zero), R_c, R_c),)
        )
        times = np.arange(t_c, t_d, self.settings.check_dt)
        times = np.append(times, t_d) if t_d - times[-1] > 1e-9 else times
        if len(times) < 3:
            times = np.linspace(t_c, t_d, 3)
        P, V, _, R, W = stop.evaluate(times)
        q, reachable = follow_path(self.robot.geometry, q_c, P, R)
        if not reachable.all():
            return f"unreachable at t={times[np.argmin(reachable)]:.3f} s"
        try:
            twist = np.concatenate([V, W], axis=1)[..., None]
            qd = np.linalg.solve(self.robot.jacobian(q), twist)[..., 0]
        except np.linalg.LinAlgError:
            return "singular Jacobian while stopping"
        qdd = np.gradient(qd, times, axis=0)
        qdd[-1] = 0.0
        return times, q, qd, qdd

    @staticmethod
    def _join(*pieces: tuple) -> SampledJointTrajectory:
        return SampledJointTrajectory(
            *(np.concatenate(parts) for parts in zip(*pieces, strict=True))
        )

    def direct_trajectory(
        self, prediction: BallPrediction, state: RobotState, t_c: float
    ) -> tuple[SampledJointTrajectory | None, str, float, Array]:
        """The joint trajectory of a direct catch at t_c, or None and why not; and t_d and R_c.

        Approach (t_now to t_c): a quintic per joint (eq. 9 in joint space) from the current
        state to the IK solution of the contact pose with the best w_j + w_d, arriving with the
        joint rates and accelerations that give the plate the ball's velocity and acceleration
        (eq. 6). A Cartesian quintic from the ready pose to a catch pose often leaves the
        workspace or needs the arm to change IK branch on the way; in joint space it does not.
        Deceleration (t_c to t_d): the plate's Cartesian quintic of eq. (8), mapped to the
        joints on the contact configuration's branch.
        """
        p_c, v_c, a_c, normal, t_d, p_d = self.contact_state(prediction, t_c)
        R_c = _align(self.robot.fk(state.q)[1], normal)
        q_c = self._best_solution(p_c, R_c, state.q, v_c)
        if q_c is None:
            return None, "contact pose unreachable", t_d, R_c
        try:
            qd_c, qdd_c = self._joint_rates(q_c, v_c, a_c)
        except np.linalg.LinAlgError:
            return None, "singular at contact", t_d, R_c
        approach = self._joint_segment(
            state.t, t_c, (state.q, state.qd, np.zeros(6)), (q_c, qd_c, qdd_c)
        )
        stop = self._stop_segment(q_c, t_c, t_d, p_c, v_c, a_c, p_d, R_c)
        if isinstance(stop, str):
            return None, stop, t_d, R_c
        stop[3][0] = qdd_c
        return self._join(approach, stop), "ok", t_d, R_c

    # ---- the indirect catch ------------------------------------------------------------------
    def rebound(
        self, prediction: BallPrediction, t_r: float
    ) -> tuple[Array, Array, Array, float, float]:
        """The first contact of an indirect catch (eq. 10): plate centre at rest p_r, normal
        n = -s/|s| with s = v/|v| + g/|g|. Under A1 and A2 the ball then rises straight up at
        u = c_r |v|; the second contact t_c is chosen on its way down, between the moment it
        falls at ``second_contact_speed`` and its return to the impact height, where the level
        plate can match the ball with the smallest share of the joint speed limits. Returns
        (p_r, n, ball centre at impact, u, t_c)."""
        p_b, v_b, _ = (x[0] for x in prediction.state(np.array([t_r])))
        normal = vertical_rebound_normal(v_b, prediction.gravity)
        p_r = p_b - self.ball_radius * normal  # eq. (10)
        u = self.restitution * float(np.linalg.norm(v_b))
        g = float(np.linalg.norm(prediction.gravity))
        up = -prediction.gravity / g
        # from the slowest wanted descent down to the return to the impact height: the second
        # contact where the level plate can match the falling ball with the smallest share of
        # the joint speed limits (high and slow needs a stretched arm near the elbow
        # singularity; low and fast needs fast joints)
        speeds = np.arange(min(self.settings.second_contact_speed, u), u + 1e-9, 0.1)
        best_tau, best_ratio = 2.0 * u / g, np.inf
        for w in speeds:
            tau = (u + w) / g
            ball = p_b + up * (u * tau - 0.5 * g * tau**2)
            q = self._best_solution(
                ball - self.ball_radius * up, np.eye(3), self.robot.ready, -w * up
            )
            if q is None:
                continue
            try:
                qd = np.linalg.solve(self.robot.jacobian(q), np.concatenate([-w * up, np.zeros(3)]))
            except np.linalg.LinAlgError:
                continue
            ratio = float(np.max(np.abs(qd) / self.robot.velocity_limits))
            if ratio < best_ratio:
                best_tau, best_ratio = tau, ratio
        return p_r, normal, p_b, u, t_r + best_tau

    def indirect_trajectory(
        self, prediction: BallPrediction, state: RobotState, t_r: float
    ) -> tuple[SampledJointTrajectory | None, str, float, float, Array]:
        """Three quintic phases: to the rebound pose at rest by t_r (eq. 10); from there to the
        second contact under the ball, level and moving down with it (eq. 6 with a vertical
        ball velocity); the stop (eq. 7, 8). Returns (joints or None, reason, t_c, t_d, p_c)."""
        p_r, n_r, p_impact, u, t_c = self.rebound(prediction, t_r)
        g = prediction.gravity
        g_norm = float(np.linalg.norm(g))
        up = -g / g_norm
        tau = t_c - t_r
        ball_c = p_impact + up * (u * tau - 0.5 * g_norm * tau**2)  # straight up and down (A1)
        v_c = up * (u - g_norm * tau)  # coming down at second_contact_speed
        p_c = ball_c - self.ball_radius * up  # eq. (6) with v_b straight down
        speed_c = float(np.linalg.norm(v_c))
        t_d = t_c + speed_c / self.settings.deceleration
        p_d = p_c + v_c * (t_d - t_c) + 0.5 * self.settings.deceleration * up * (t_d - t_c) ** 2
        R_r = _align(self.robot.fk(state.q)[1], n_r)
        q_r = self._best_solution(p_r, R_r, state.q)
        if q_r is None:
            return None, "rebound pose unreachable", t_c, t_d, p_c
        R_c = _align(R_r, up)
        q_c = self._best_solution(p_c, R_c, q_r, v_c)
        if q_c is None:
            return None, "second-contact pose unreachable", t_c, t_d, p_c
        try:
            qd_c, qdd_c = self._joint_rates(q_c, v_c, g)
        except np.linalg.LinAlgError:
            return None, "singular at the second contact", t_c, t_d, p_c
        rest = (q_r, np.zeros(6), np.zeros(6))
        approach = self._joint_segment(state.t, t_r, (state.q, state.qd, np.zeros(6)), rest)
        # run-up: wait at rest on the line of the catch, as far above it as the ball's speed
        # needs at |a_e| (the stop phase played backwards), then accelerate down with the ball
        t_s = t_c - speed_c / self.settings.deceleration
        p_s = p_c + up * 0.5 * speed_c**2 / self.settings.deceleration
        q_s = self._best_solution(p_s, R_c, q_c)
        if q_s is None or t_s <= t_r + 0.05:
            return None, "no room for the run-up", t_c, t_d, p_c
        waiting = (q_s, np.zeros(6), np.zeros(6))
        under = self._join(
            self._joint_segment(t_r, t_s, rest, waiting),
            self._joint_segment(t_s, t_c, waiting, (q_c, qd_c, qdd_c)),
        )
        under = (under.times, under.q, under.qd, under.qdd)
        stop = self._stop_segment(q_c, t_c, t_d, p_c, v_c, g, p_d, R_c)
        if isinstance(stop, str):
            return None, stop, t_c, t_d, p_c
        stop[3][0] = qdd_c
        # while the ball flies up and down above it, the plate must stay clear below it
        times, q_under = under[0], under[1]
        flying = times > t_r + self.ball_radius / max(u, 1e-6) * 0.5
        if flying.any():
            tau_s = times[flying] - t_r
            ball_z = p_impact[2] + u * tau_s - 0.5 * g_norm * tau_s**2
            plate_z = self.robot.fk(q_under[flying])[0][:, 2]
            gap = ball_z - self.ball_radius - plate_z
            if (gap < -1e-3).any():
                k = int(np.argmax(gap < -1e-3))
                return (
                    None,
                    f"plate hits the rising ball at t={times[flying][k]:.3f} s",
                    t_c,
                    t_d,
                    p_c,
                )
        return self._join(approach, under, stop), "ok", t_c, t_d, p_c

    def rebound_candidates(self, prediction: BallPrediction, t_now: float) -> list[Candidate]:
        """The best-scored first-contact points of an indirect catch (plate at rest, eq. 10)."""
        times = self._candidate_times(prediction, t_now)
        p_b, v_b, _ = prediction.state(times)
        s_vec = v_b / np.linalg.norm(
            v_b, axis=1, keepdims=True
        ) + prediction.gravity / np.linalg.norm(prediction.gravity)
        normals = -s_vec / np.linalg.norm(s_vec, axis=1, keepdims=True)
        p_plate = p_b - self.ball_radius * normals
        return self._best(times, p_plate, normals)

    # ---- feasibility ---------------------------------------------------------------------------
    def check(self, joints: SampledJointTrajectory) -> str:
        """``feasible``, or the first violation of a joint trajectory (with its time)."""
        s, robot = self.settings, self.robot
        times, Q, Qd, Qdd = joints.times, joints.q, joints.qd, joints.qdd
        low, high = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
        outside = (Q < low - 1e-9) | (Q > high + 1e-9)
        if outside.any():
            i, j = np.argwhere(outside)[0]
            return f"joint range: joint{j + 1} {Q[i, j]:.3f} rad at t={times[i]:.3f} s"
        too_fast = np.abs(Qd) > s.speed_margin * robot.velocity_limits
        if too_fast.any():
            i, j = np.argwhere(too_fast)[0]
            return f"joint speed: joint{j + 1} {abs(Qd[i, j]):.2f} rad/s at t={times[i]:.3f} s"
        P, R = robot.fk(Q)
        lowest_rim = P[:, 2] - s.plate_radius * np.sqrt(np.clip(1.0 - R[:, 2, 2] ** 2, 0.0, 1.0))
        if (lowest_rim < s.floor_clearance).any():
            i = int(np.argmax(lowest_rim < s.floor_clearance))
            return f"floor: plate rim {lowest_rim[i]:.3f} m high at t={times[i]:.3f} s"
        wrist = P - robot.geometry.d6 * R[:, :, 2]
        for name, points in (("plate", P), ("wrist", wrist)):
            near = (np.hypot(points[:, 0], points[:, 1]) < s.base_keep_out) & (
                points[:, 2] < s.base_height
            )
            if near.any():
                return (
                    f"self-collision: {name} near the base at t={times[int(np.argmax(near))]:.3f} s"
                )
        stride = max(1, round(s.torque_dt / s.check_dt))
        limit = s.torque_margin * robot.torque_limits
        for i in range(0, len(times), stride):
            tau = self.dynamics.inverse_dynamics(Q[i], Qd[i], Qdd[i])
            if np.any(np.abs(tau) > limit):
                j = int(np.argmax(np.abs(tau) / limit))
                return f"torque: joint{j + 1} {abs(tau[j]):.0f} N m at t={times[i]:.3f} s"
        return "feasible"

    # ---- the decision ----------------------------------------------------------------------
    def plan(self, prediction: BallPrediction, state: RobotState) -> CatchPlan:
        """Try the direct-catch candidates in order of score, then the indirect ones; the first
        feasible one is the plan, else ``none``.

        ``state`` may be any moment of a flight: a plan can be recomputed from a refined
        prediction, starting from the robot's current joints and rates.
        """
        tried = []
        for candidate in self.candidates(prediction, state.t):
            joints, reason, t_d, _ = self.direct_trajectory(prediction, state, candidate.t_c)
            reason = self.check(joints) if joints is not None else reason
            feasible = reason == "feasible"
            tried.append(dataclasses.replace(candidate, feasible=feasible, reason=reason))
            if feasible:
                return CatchPlan(
                    strategy="direct",
                    t_plan=state.t,
                    t_c=candidate.t_c,
                    t_d=t_d,
                    catch_point=candidate.p_plate,
                    normal=candidate.normal,
                    joints=joints,
                    candidates=tuple(tried),
                )
        for candidate in self.rebound_candidates(prediction, state.t):
            joints, reason, t_c, t_d, p_c = self.indirect_trajectory(
                prediction, state, candidate.t_c
            )
            reason = self.check(joints) if joints is not None else reason
            feasible = reason == "feasible"
            tried.append(
                dataclasses.replace(candidate, feasible=feasible, reason=f"indirect: {reason}")
            )
            if feasible:
                return CatchPlan(
                    strategy="indirect",
                    t_plan=state.t,
                    t_r=candidate.t_c,
                    t_c=t_c,
                    t_d=t_d,
                    rebound_point=candidate.p_plate,
                    rebound_normal=candidate.normal,
                    catch_point=p_c,
                    normal=np.array([0.0, 0.0, 1.0]),
                    joints=joints,
                    candidates=tuple(tried),
                )
        return CatchPlan(strategy="none", t_plan=state.t, candidates=tuple(tried))


def plate_state(
    robot: Robot, joints: SampledJointTrajectory, t: float
) -> tuple[Array, Array, Array]:
    """Plate-centre position (3,), rotation (3, 3) and linear velocity (3,) along a plan."""
    q, qd, _ = joints.evaluate(t)
    p, R = robot.fk(q)
    return p, R, (robot.jacobian(q) @ qd)[:3]
