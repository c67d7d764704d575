"""The catch planner (paper III-C.2): candidates, the direct catch, feasibility, the plan.

It plans balls up to about 3.5 m/s from the ready pose; faster ones (the paper-like throws
arrive at 4-5 m/s) mostly exceed what the RX90B's joint speeds and joint 5's range allow, and
get ``none`` (docs/planning.md has the measurements).

From a ball prediction and the robot's current state:

1. Candidates: the predicted ball positions inside the catch region, each with the plate pose
   of a direct catch there (eq. 6), scored by w_j + w_d from the look-up table; the 10 best
   (at least ``candidate_spacing`` apart in time) are tried in order.
2. Direct catch: at the contact time t_c the plate centre is the ball centre plus r_b along the
   ball's velocity, moving with the ball's velocity and acceleration, its normal opposite the
   velocity (eq. 6); it then decelerates along the contact velocity at |a_e| = 30 m/s^2 until
   t_d = t_c + |v_b| / |a_e| (eq. 7) and stops there (eq. 8). Both phases are quintics (eq. 9):
   the approach in joint space (see `CatchPlanner.direct_trajectory` for why), the stop in
   Cartesian space with the orientation of the contact. Every IK solution of the contact is
   screened (approach, contact rates, room to stop) before the best are built.
3. Feasibility: the joint trajectory sampled every ``check_dt`` is checked for joint ranges,
   joint speeds, floor clearance, the base's keep-out zone and (every ``torque_dt``) the torque
   limits with the controller's inverse dynamics; the first violation is recorded with its time.
4. Indirect catch, if no direct one is feasible (eq. 10): the plate waits at rest, tilted so
   that under A1 and A2 the ball rebounds straight up; it then moves under the ball, level, and
   meets it on its way down with the ball's velocity (the contact height searched,
   `second_contacts`), and stops as in a direct catch. Three quintic phases (the second with a
   wait and a run-up).
5. The result is a `CatchPlan`: strategy (``direct``, ``indirect``, ``none``), contact times,
   the catch point, the joint trajectory and the diagnostics of every candidate. ``none``
   leaves the robot where it is.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field

import numpy as np

from ballcatch.estimation.impact import vertical_rebound_normal
from ballcatch.estimation.prediction import BallPrediction
from ballcatch.planning.lut import ManipulabilityTable
from ballcatch.planning.measures import ManipulabilityModel
from ballcatch.planning.quintic import QuinticSegment
from ballcatch.planning.trajectory import SampledJointTrajectory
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
        second_contact_speed, second_contact_step: the slowest downward speed of the
            rebounding ball at which the second contact of an indirect catch is considered, and
            the step of the speeds tried from there to the rebound speed, m/s.
        branch_tries: contact configurations built and checked per candidate, best first.
        min_approach: shortest approach a robot at rest may take (it may wait before), s.
        min_transfer: least time from the first contact of an indirect catch to its run-up, s.
        speed_ranking: after the paper's candidates, try direct-catch points ranked by the
            joint-speed load of matching the ball (`speed_ranked_candidates`);
            speed_ranking_stride: every how many candidate times are ranked so.
        level_while_stopping: turn the plate level during the stop of a direct catch (else
            it keeps the contact orientation; see `_stop_segment`); level_time: the least
            time from contact to level, s.
        min_stop_height: the lowest an indirect catch's level plate may stop, above
            ``floor_clearance``, m.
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
    second_contact_step: float = 0.25
    branch_tries: int = 2
    min_approach: float = 0.15
    min_transfer: float = 0.1
    min_stop_height: float = 0.2
    speed_ranking: bool = False
    level_while_stopping: bool = True
    level_time: float = 0.15
    speed_ranking_stride: int = 2


@dataclass(frozen=True)
class RobotState:
    """The robot as the planner starts from it: time t (s), joints q (6,), qd (6,) and
    qdd (6,) (None: zero)."""

    t: float
    q: Array
    qd: Array
    qdd: Array | None = None

    @property
    def start(self) -> tuple[Array, Array, Array]:
        """(q, qd, qdd) for the first quintic of a plan."""
        return self.q, self.qd, np.zeros(6) if self.qdd is None else self.qdd


@dataclass(frozen=True)
class Candidate:
    """One catch point tried: contact time, plate pose there, score, and the outcome."""

    t_c: float
    p_plate: Array
    normal: Array
    score: float
    feasible: bool = False
    reason: str = "not tried"
    ranking: str = "table"  # "table": by w_j + w_d (the paper); "speed": by joint-speed load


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

    # ---- joint configurations and their screening -----------------------------------------
    def _solutions(self, p: Array, R: Array) -> Array:
        """All IK solutions (k, 6) of the plate pose (p, R); (0, 6) if unreachable."""
        solutions = self.robot.ik(p, R)
        return np.array(solutions) if solutions else np.empty((0, 6))

    def _contact_rates(self, Q: Array, v: Array, a: Array) -> tuple[Array, Array, Array]:
        """Joint rates and accelerations (k, 6) that move the plate centre at v, a (3,) without
        turning it, in each configuration of Q (k, 6), and their joint-speed load
        max_i |qd_i| / qd_i,max (k,); rows of a singular configuration are inf.

        Eq. (6) constrains the normal at t_c, not its rate; the plate is not turned at contact
        so that it keeps the contact orientation while it stops. (Letting it turn, with the
        least-loaded rates that still match the ball's linear velocity, was tried: it lowers
        the contact's speed load by about a quarter but made no further throw of 60 tried
        plannable, the joints then run into their ranges while stopping.)
        """
        J = self.robot.jacobian(Q)
        twist = np.broadcast_to(np.concatenate([v, np.zeros(3)]), (len(Q), 6))
        Qd = np.full((len(Q), 6), np.inf)
        Qdd = np.full((len(Q), 6), np.inf)
        h = 1e-5
        for k in range(len(Q)):
            try:
                Qd[k] = np.linalg.solve(J[k], twist[k])
                J_dot = (
                    self.robot.jacobian(Q[k] + h * Qd[k]) - self.robot.jacobian(Q[k] - h * Qd[k])
                ) / (2 * h)
                Qdd[k] = np.linalg.solve(J[k], np.concatenate([a, np.zeros(3)]) - J_dot @ Qd[k])
            except np.linalg.LinAlgError:
                Qd[k] = Qdd[k] = np.inf
        load = np.max(np.abs(Qd) / self.robot.velocity_limits, axis=1)
        return Qd, Qdd, load

    def _stop_room(self, Q: Array, Qd: Array, duration: float) -> Array:
        """Whether each contact configuration (k, 6) moving at Qd (k, 6) can come to rest
        within the joint ranges in ``duration`` s (k,): a joint decelerating evenly travels
        qd T / 2 more. Cheap; filters contacts near a limit that a joint runs into."""
        end = Q + 0.5 * Qd * duration
        return self.robot.within_joint_limits(end)

    def _screen(
        self, t0: float, t1: float, start: tuple[Array, Array, Array], ends: tuple
    ) -> tuple[Array, Array]:
        """Joint quintics from ``start`` (three (6,)) at t0 to each of ``ends`` (three (k, 6))
        at t1, sampled coarsely: the peak joint-speed load (k,) and whether they stay inside
        the joint ranges (k,)."""
        Q, Qd, Qdd = ends
        k = len(Q)
        segment = QuinticSegment.between(
            t0, t1, tuple(np.tile(x, k) for x in start), (Q.ravel(), Qd.ravel(), Qdd.ravel())
        )
        times = np.linspace(t0, t1, 25)
        q, qd, _ = segment.evaluate(times)
        q, qd = q.reshape(len(times), k, 6), qd.reshape(len(times), k, 6)
        limits = self.robot.joint_limits
        inside = np.all((q >= limits[:, 0]) & (q <= limits[:, 1]), axis=(0, 2))
        load = np.max(np.abs(qd) / self.robot.velocity_limits, axis=(0, 2))
        return load, inside

    def _approach(self, state: RobotState, t_end: float, ends: tuple) -> tuple[Array, Array, Array]:
        """For each end state (three (k, 6)) reached at t_end: the start time of the best joint
        quintic from the robot's state (k,), its peak joint-speed load (k,) and whether it
        stays in range (k,).

        A robot at rest may wait before it moves: a quintic stretched over a long lead time
        must swing back first to arrive with a contact's joint rates, and can leave the joint
        range doing so; a shorter one starting later does not. Tried: the whole lead time and
        shorter ones down to ``min_approach``.
        """
        s = self.settings
        lead = t_end - state.t
        at_rest = bool(np.all(np.abs(state.qd) < 1e-6))
        fractions = (1.0, 0.8, 0.65, 0.5, 0.4, 0.3) if at_rest else (1.0,)
        start = state.start
        best_t0 = np.full(len(ends[0]), state.t)
        best_load = np.full(len(ends[0]), np.inf)
        best_inside = np.zeros(len(ends[0]), dtype=bool)
        for fraction in fractions:
            duration = fraction * lead
            if fraction < 1.0 and duration < s.min_approach:
                break
            load, inside = self._screen(t_end - duration, t_end, start, ends)
            better = (inside & ~best_inside) | ((inside == best_inside) & (load < best_load))
            best_t0 = np.where(better, t_end - duration, best_t0)
            best_load = np.where(better, load, best_load)
            best_inside |= inside
        return best_t0, best_load, best_inside

    def _ranked(self, Q: Array, load: Array, inside: Array) -> list[int]:
        """Indices of configurations worth building, best first: those within the speed
        margin and the joint ranges by w_j + w_d (the paper's criteria), then the rest by
        load; at most ``branch_tries``."""
        s = self.settings
        ok = inside & (load <= s.speed_margin)
        score = np.array([self.table_model.score(q) for q in Q]) if ok.any() else np.zeros(len(Q))
        order = sorted(range(len(Q)), key=lambda k: (not ok[k], -score[k] if ok[k] else load[k]))
        return order[: s.branch_tries]

    def _joint_segment(self, t_from: float, t0: float, t1: float, start: tuple, end: tuple):
        """A quintic per joint from ``start = (q, qd, qdd)`` at t0 to ``end`` at t1, sampled
        every ``check_dt`` from t_from (holding the start before t0; t1 excluded)."""
        times = np.arange(t_from, t1, self.settings.check_dt)
        q, qd, qdd = QuinticSegment.between(t0, t1, start, end).evaluate(times)
        return times, q, qd, qdd

    # ---- the stop after contact ------------------------------------------------------------
    def _stop_segment(
        self,
        q_c: Array,
        t_c: float,
        t_d: float,
        contact: tuple[Array, Array, Array],
        p_d: Array,
        R_c: Array,
    ) -> tuple | str:
        """The deceleration after contact (eq. 8) in joint space, or why it fails.

        The plate centre follows the quintic from the contact state ``contact = (p, v, a)`` to
        rest at the eq. (8) point p_d by t_d. The paper leaves the orientation of this phase to
        the balancing control; the plan turns the plate from the contact orientation R_c to
        level (``level_while_stopping``: the smallest turn, rest to rest about one axis, over
        ``level_time`` from t_c or until t_d if that is later), so that the ball comes to lie
        on a level plate (the balancing control adds its corrections on top), or holds R_c.
        Mapped to the joints on the branch of q_c by the path IK (exact). The samples end when
        the plate is at rest and level.
        """
        from scipy.spatial.transform import Rotation

        zero = np.zeros(3)
        position = QuinticSegment.between(t_c, t_d, contact, (p_d, zero, zero))
        level = self.settings.level_while_stopping
        R_d = _align(R_c, np.array([0.0, 0.0, 1.0])) if level else R_c
        t_end = max(t_d, t_c + self.settings.level_time) if level else t_d
        turn = (Rotation.from_matrix(R_d) * Rotation.from_matrix(R_c).inv()).as_rotvec()
        angle = QuinticSegment.between(t_c, t_end, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
        times = self._stop_times(t_c, t_end)
        times = np.union1d(times[np.abs(times - t_d) > 1e-4], [t_d])  # eq. (8) exactly at t_d
        P, V, _ = position.evaluate(times)  # holds p_d at rest after t_d
        s, s_dot, _ = angle.evaluate(times)
        R = (Rotation.from_rotvec(s * turn) * Rotation.from_matrix(R_c)).as_matrix()
        W = s_dot * turn
        q, reachable = follow_path(self.robot.geometry, q_c, P, R)
        if not reachable.all():
            return f"unreachable at t={times[np.argmin(reachable)]:.3f} s"
        try:
            twist = np.concatenate([V, W], axis=1)[..., None]
            qd = np.linalg.solve(self.robot.jacobian(q), twist)[..., 0]
        except np.linalg.LinAlgError:
            return "singular Jacobian while stopping"
        qd[-1] = 0.0
        qdd = np.gradient(qd, times, axis=0)
        qdd[-1] = 0.0
        return times, q, qd, qdd

    def _stop_times(self, t_c: float, t_d: float) -> Array:
        times = np.arange(t_c, t_d, self.settings.check_dt)
        times = np.append(times, t_d) if t_d - times[-1] > 1e-9 else times
        return times if len(times) >= 3 else np.linspace(t_c, t_d, 3)

    @staticmethod
    def _join(*pieces: tuple) -> SampledJointTrajectory:
        return SampledJointTrajectory(
            *(np.concatenate(parts) for parts in zip(*pieces, strict=True))
        )

    # ---- the direct catch --------------------------------------------------------------------
    def direct_trajectory(
        self, prediction: BallPrediction, state: RobotState, t_c: float
    ) -> tuple[SampledJointTrajectory | None, str, float, Array]:
        """The joint trajectory of a direct catch at t_c, or None and why not; and t_d and R_c.

        Approach (to t_c): a quintic per joint (eq. 9 in joint space) from the current state to
        a configuration of the contact pose, arriving with joint rates and accelerations that
        give the plate the ball's velocity and acceleration (eq. 6); it may start later than
        now (see `_approach`). A Cartesian quintic from the ready pose to a catch pose often
        leaves the workspace or needs the arm to change IK branch on the way; in joint space it
        does not. Of the contact configurations (every IK solution), the ones whose approach
        and contact rates stay within the joint ranges and speed limits are ranked by
        w_j + w_d; the best ``branch_tries`` are built and checked. Deceleration (t_c to t_d):
        the plate's quintic to the eq. (8) point, mapped to the joints (`_stop_segment`).
        """
        p_c, v_c, a_c, normal, t_d, p_d = self.contact_state(prediction, t_c)
        R_c = _align(self.robot.fk(state.q)[1], normal)
        Q = self._solutions(p_c, R_c)
        if not len(Q):
            return None, "contact pose unreachable", t_d, R_c
        Qd, Qdd, contact_load = self._contact_rates(Q, v_c, a_c)
        finite = np.all(np.isfinite(Qd), axis=1) & np.all(np.isfinite(Qdd), axis=1)
        if not finite.any():
            return None, "singular at contact", t_d, R_c
        Q, Qd, Qdd, contact_load = Q[finite], Qd[finite], Qdd[finite], contact_load[finite]
        t0, load, inside = self._approach(state, t_c, (Q, Qd, Qdd))
        load = np.maximum(load, contact_load)
        inside &= self._stop_room(Q, Qd, t_d - t_c)
        reason = "no configuration"
        for k in self._ranked(Q, load, inside):
            approach = self._joint_segment(state.t, t0[k], t_c, state.start, (Q[k], Qd[k], Qdd[k]))
            stop = self._stop_segment(Q[k], t_c, t_d, (p_c, v_c, a_c), p_d, R_c)
            if isinstance(stop, str):
                reason = stop
                continue
            stop[3][0] = Qdd[k]
            joints = self._join(approach, stop)
            reason = self.check(joints)
            if reason == "feasible":
                return joints, reason, t_d, R_c
        return None, reason, t_d, R_c

    # ---- the indirect catch ------------------------------------------------------------------
    def rebound(self, prediction: BallPrediction, t_r: float) -> tuple[Array, Array, Array, float]:
        """The first contact of an indirect catch (eq. 10): plate centre at rest p_r, normal
        n = -s/|s| with s = v/|v| + g/|g|. Under A1 and A2 the ball then rises straight up at
        u = c_r |v|. Returns (p_r, n, ball centre at impact, u)."""
        p_b, v_b, _ = (x[0] for x in prediction.state(np.array([t_r])))
        normal = vertical_rebound_normal(v_b, prediction.gravity)
        p_r = p_b - self.ball_radius * normal  # eq. (10)
        u = self.restitution * float(np.linalg.norm(v_b))
        return p_r, normal, p_b, u

    def _stops_high_enough(self, ball_height: float, speed: float) -> bool:
        """Whether a level plate meeting the ball (centre ``ball_height``, m) falling at
        ``speed`` (m/s) stops at least ``floor_clearance + min_stop_height`` above the floor."""
        s = self.settings
        stop_end = ball_height - self.ball_radius - 0.5 * speed**2 / s.deceleration
        return stop_end >= s.floor_clearance + s.min_stop_height

    def second_contacts(self, p_impact: Array, u: float, t_r: float, gravity: Array) -> list:
        """The second contacts considered after a vertical rebound at u (m/s) from p_impact at
        t_r: the ball on its way down at speeds w from ``second_contact_speed`` in steps of
        ``second_contact_step``, past the impact height (the plate, out of the way below,
        may meet it lower) until the level plate's stop would end lower than
        ``floor_clearance + min_stop_height`` above the floor. Each is (t_c, ball centre (3,),
        ball velocity (3,)) with t_c = t_r + (u + w) / g (A1)."""
        s = self.settings
        g = float(np.linalg.norm(gravity))
        up = -gravity / g
        apex = p_impact[2] + 0.5 * u**2 / g  # of the ball centre, world z up
        contacts = []
        for w in np.arange(min(s.second_contact_speed, u), 2.5 * u, s.second_contact_step):
            tau = (u + w) / g
            ball = p_impact + up * (u * tau - 0.5 * g * tau**2)
            if not self._stops_high_enough(apex - 0.5 * w**2 / g, w):
                break
            contacts.append((t_r + tau, ball, -w * up))
        return contacts

    def indirect_trajectory(
        self, prediction: BallPrediction, state: RobotState, t_r: float
    ) -> tuple[SampledJointTrajectory | None, str, float, float, Array]:
        """Three quintic phases: to the rebound pose at rest by t_r (eq. 10); from there, level,
        to a waiting pose above the second contact and down with the ball to meet it (eq. 6
        with a vertical ball velocity); the stop (eq. 7, 8). Returns (joints or None, reason,
        t_c, t_d, p_c).

        Searched: the rebound configurations (IK solutions, approach within range and speed),
        the second-contact speed (`second_contacts`) and its configurations; the combination
        with the least joint-speed load over the transfer, the run-up and the contact is
        built first (at most ``branch_tries`` are built and checked). The run-up is the stop
        played backwards: the plate waits at rest w^2 / (2 |a_e|) above the contact and
        accelerates down with the ball.
        """
        s = self.settings
        p_r, n_r, p_impact, u = self.rebound(prediction, t_r)
        g = prediction.gravity
        g_norm = float(np.linalg.norm(g))
        R_r = _align(self.robot.fk(state.q)[1], n_r)
        Q_r = self._solutions(p_r, R_r)
        if not len(Q_r):
            return None, "rebound pose unreachable", t_r, t_r, p_r
        zeros = np.zeros_like(Q_r)
        t0_r, load_r, inside_r = self._approach(state, t_r, (Q_r, zeros, zeros))
        usable = inside_r & (load_r <= s.speed_margin)
        if not usable.any():
            return None, "no approach to the rebound pose", t_r, t_r, p_r
        Q_r, t0_r, load_r = Q_r[usable], t0_r[usable], load_r[usable]
        rest6 = np.zeros(6)
        starts = [(t_r, q, rest6, rest6, load) for q, load in zip(Q_r, load_r, strict=True)]
        contacts = [(t, ball, v, g) for t, ball, v in self.second_contacts(p_impact, u, t_r, g)]

        def ball_z(times: Array) -> Array:  # the ideal vertical rebound (A1, A2)
            return p_impact[2] + u * (times - t_r) - 0.5 * g_norm * (times - t_r) ** 2

        def prefix(i: int) -> tuple:
            rest = (Q_r[i], np.zeros(6), np.zeros(6))
            start = state.start
            return self._joint_segment(state.t, t0_r[i], t_r, start, rest)

        result = self._second_contact(starts, contacts, R_r, ball_z, t_r, prefix)
        if isinstance(result, str):
            return None, result, t_r, t_r, p_r
        joints, t_c, t_d, p_c = result
        return joints, "feasible", t_c, t_d, p_c

    def refine_second_contact(
        self, prediction: BallPrediction, state: RobotState, plan: CatchPlan
    ) -> CatchPlan | None:
        """The second contact of an indirect ``plan`` planned again, after the first contact,
        from a prediction of the rebounding ball made from fresh measurements (not A1/A2), and
        from the robot's current state; None if no feasible one is found (keep the old).

        The contacts are where the predicted ball comes down at the speeds of
        `second_contacts` (its velocity, vertical or not, sets the plate normal, eq. 6)."""
        g = prediction.gravity
        up = -g / float(np.linalg.norm(g))
        times = np.arange(state.t + self.settings.min_transfer, state.t + 1.5, 0.002)
        horizon = getattr(prediction, "horizon", None)
        if horizon is not None:
            times = times[times <= prediction.t0 + horizon]
        if len(times) < 2:
            return None
        P, V, A = prediction.state(times)
        falling = -(V @ up)
        contacts = []
        s = self.settings
        for w in np.arange(s.second_contact_speed, 8.0, s.second_contact_step):
            k = int(np.argmax(falling >= w))
            if falling[k] < w:
                break
            if not self._stops_high_enough(P[k] @ up, w):
                break
            contacts.append((float(times[k]), P[k], V[k], A[k]))
        if not contacts:
            return None
        starts = [(state.t, *state.start, 0.0)]

        def ball_z(t: Array) -> Array:
            return prediction.state(np.atleast_1d(t))[0] @ up

        R_now = self.robot.fk(state.q)[1]
        result = self._second_contact(starts, contacts, R_now, ball_z, state.t, None)
        if isinstance(result, str):
            return None
        joints, t_c, t_d, p_c = result
        return dataclasses.replace(
            plan, t_plan=state.t, t_c=t_c, t_d=t_d, catch_point=p_c, joints=joints
        )

    def _second_contact(self, starts, contacts, R_from, ball_z, t_free, prefix) -> tuple | str:
        """The search and build shared by `indirect_trajectory` and `refine_second_contact`.

        Args:
            starts: (t0, q0, qd0, qdd0, load) transfer starts: the rebound configurations at rest at
                t_r, or the robot's current state; ``load`` is what reaching it already costs.
            contacts: (t_c, ball centre, ball velocity, ball acceleration) to try.
            R_from: a plate rotation to turn (minimally) onto each contact normal.
            ball_z: ball-centre height (m) at given times (s), for the clearance check.
            t_free: from when the plate must stay below the ball, s.
            prefix: index of a start -> the joint samples before its t0, or None.
        Returns (joints, t_c, t_d, p_c) or the reason none is feasible.
        """
        s = self.settings
        options = []  # (load, t_c, t_s, p_c, v_c, a_c, R_c, start index, q_s, q_c, qd_c, qdd_c)
        last = "no second contact"
        rest6 = np.zeros(6)
        for t_c, ball_c, v_c, a_c in contacts:
            speed = float(np.linalg.norm(v_c))
            direction = v_c / speed
            t_s = t_c - speed / s.deceleration
            if t_s < min(t0 for t0, *_ in starts) + s.min_transfer:
                last = "no room for the run-up"
                continue
            p_c = ball_c + self.ball_radius * direction  # eq. (6)
            R_c = _align(R_from, -direction)
            Q_c = self._solutions(p_c, R_c)
            if not len(Q_c):
                last = "second-contact pose unreachable"
                continue
            Qd_c, Qdd_c, load_c = self._contact_rates(Q_c, v_c, a_c)
            # run-up start, contact and stop end on each contact configuration's branch
            lift = 0.5 * speed**2 / s.deceleration
            line = p_c + direction * np.linspace(-lift, lift, 9)[:, None]
            R_line = np.broadcast_to(R_c, (9, 3, 3))
            for k in range(len(Q_c)):
                if not np.all(np.isfinite(Qd_c[k])) or load_c[k] > s.speed_margin:
                    continue
                Q_line, reachable = follow_path(self.robot.geometry, Q_c[k], line, R_line)
                if not (reachable.all() and self.robot.within_joint_limits(Q_line).all()):
                    last = "second contact's stroke leaves the joint range"
                    continue
                q_s = Q_line[0]
                run_up, inside_run = self._screen(
                    t_s, t_c, (q_s, rest6, rest6), (Q_c[k][None], Qd_c[k][None], Qdd_c[k][None])
                )
                if not inside_run[0]:
                    last = "second contact's run-up leaves the joint range"
                    continue
                ends = (q_s[None], np.zeros((1, 6)), np.zeros((1, 6)))
                for i, (t0, q0, qd0, qdd0, load0) in enumerate(starts):
                    if t_s < t0 + s.min_transfer:
                        continue
                    transfer, inside = self._screen(t0, t_s, (q0, qd0, qdd0), ends)
                    if not inside[0]:
                        last = "transfer to the second contact leaves the joint range"
                        continue
                    load = max(load0, transfer[0], run_up[0], load_c[k])
                    options.append(
                        (load, t_c, t_s, p_c, v_c, a_c, R_c, i, q_s, Q_c[k], Qd_c[k], Qdd_c[k])
                    )
        if not options:
            return last
        options.sort(key=lambda option: option[0])
        reason = last
        for option in options[: s.branch_tries]:
            _, t_c, t_s, p_c, v_c, a_c, R_c, i, q_s, q_c, qd_c, qdd_c = option
            t0, q0, qd0, qdd0, _ = starts[i]
            speed = float(np.linalg.norm(v_c))
            t_d = t_c + speed / s.deceleration
            a_stop = -s.deceleration * v_c / speed
            p_d = p_c + v_c * (t_d - t_c) + 0.5 * a_stop * (t_d - t_c) ** 2  # eq. (8)
            waiting = (q_s, rest6, rest6)
            transfer = self._joint_segment(t0, t0, t_s, (q0, qd0, qdd0), waiting)
            run_up = self._joint_segment(t_s, t_s, t_c, waiting, (q_c, qd_c, qdd_c))
            stop = self._stop_segment(q_c, t_c, t_d, (p_c, v_c, a_c), p_d, R_c)
            if isinstance(stop, str):
                reason = stop
                continue
            stop[3][0] = qdd_c
            pieces = ([] if prefix is None else [prefix(i)]) + [transfer, run_up, stop]
            joints = self._join(*pieces)
            reason = self._clear_of_ball(joints, t_free, t_c, ball_z)
            if reason == "feasible":
                reason = self.check(joints)
            if reason == "feasible":
                return joints, t_c, t_d, p_c
        return reason

    def _clear_of_ball(
        self, joints: SampledJointTrajectory, t_free: float, t_c: float, ball_z
    ) -> str:
        """``feasible`` if the plate centre stays below the ball centre by r_b (1 mm slack)
        from shortly after ``t_free`` (the ball leaving the first contact) to the second
        contact t_c, else when it does not; ``ball_z`` gives the ball-centre height at times."""
        times = joints.times
        flying = (times > t_free + 0.02) & (times < t_c)
        if not flying.any():
            return "feasible"
        plate_z = self.robot.fk(joints.q[flying])[0][:, 2]
        gap = ball_z(times[flying]) - self.ball_radius - plate_z
        if (gap < -1e-3).any():
            hit = times[flying][int(np.argmax(gap < -1e-3))]
            return f"plate hits the rising ball at t={hit:.3f} s"
        return "feasible"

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
    def speed_ranked_candidates(
        self, prediction: BallPrediction, t_now: float, exclude: list[Candidate]
    ) -> list[Candidate]:
        """Direct-catch points ranked by the joint-speed load of matching the ball there (the
        least over the IK solutions, `_contact_rates`), at most ``candidates`` within the speed
        margin, ``candidate_spacing`` apart, none at a time already tried (``exclude``).

        Beyond the paper: its candidates are ranked by w_j + w_d alone, which favours the middle
        of the workspace, where this arm cannot move the plate at a 4-5 m/s ball's velocity; the
        catchable points of such throws lie low and far out, where w_d is small.
        """
        s = self.settings
        times = self._candidate_times(prediction, t_now)[:: s.speed_ranking_stride]
        p_b, v_b, _ = prediction.state(times)
        direction = v_b / np.linalg.norm(v_b, axis=1, keepdims=True)
        p_plate = p_b + self.ball_radius * direction
        inside = np.all((p_plate >= self.region[0]) & (p_plate <= self.region[1]), axis=1)
        R_now = self.robot.fk(np.zeros(6))[1]
        loads = np.full(len(times), np.inf)
        for i in np.flatnonzero(inside):
            Q = self._solutions(p_plate[i], _align(R_now, -direction[i]))
            if len(Q):
                Qd, _, load = self._contact_rates(Q, v_b[i], np.zeros(3))
                stop_time = float(np.linalg.norm(v_b[i])) / s.deceleration
                load[~self._stop_room(Q, Qd, stop_time)] = np.inf
                loads[i] = load.min()
        chosen: list[int] = []
        tried = [c.t_c for c in exclude]
        for i in np.argsort(loads):
            if loads[i] > s.speed_margin or len(chosen) == s.candidates:
                break
            spaced = all(abs(times[i] - times[j]) >= s.candidate_spacing for j in chosen)
            if spaced and all(abs(times[i] - t) > 1e-9 for t in tried):
                chosen.append(int(i))
        if not chosen:
            return []
        scores = self.table.lookup(p_plate[chosen], -direction[chosen])
        return [
            Candidate(float(times[i]), p_plate[i], -direction[i], float(score), ranking="speed")
            for i, score in zip(chosen, scores, strict=True)
        ]

    def plan(self, prediction: BallPrediction, state: RobotState) -> CatchPlan:
        """The paper's decision (III-C.2), with one step beyond it.

        1. Direct-catch candidates in order of w_j + w_d (the paper's 10 best).
        2. If none is feasible: direct-catch points ranked by the joint-speed load of matching
           the ball (`speed_ranked_candidates`; ``speed_ranking = False`` skips this step).
        3. Then the indirect catch, at the rebound points in order of w_j + w_d.
        The first feasible one is the plan, else ``none``.

        ``state`` may be any moment of a flight: a plan can be recomputed from a refined
        prediction, starting from the robot's current joints and rates.
        """
        tried: list[Candidate] = []

        def direct(candidates: list[Candidate]) -> CatchPlan | None:
            for candidate in candidates:
                joints, reason, t_d, _ = self.direct_trajectory(prediction, state, candidate.t_c)
                feasible = joints is not None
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
            return None

        plan = direct(self.candidates(prediction, state.t))
        if plan is None and self.settings.speed_ranking:
            plan = direct(self.speed_ranked_candidates(prediction, state.t, list(tried)))
        if plan is not None:
            return plan
        for candidate in self.rebound_candidates(prediction, state.t):
            joints, reason, t_c, t_d, p_c = self.indirect_trajectory(
                prediction, state, candidate.t_c
            )
            feasible = joints is not None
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
                    normal=-prediction.gravity / np.linalg.norm(prediction.gravity),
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


def rejection_kind(reason: str) -> str:
    """A planner's rejection without its numbers: ``joint range: joint5 2.100 rad at t=0.8 s``
    becomes ``joint range of joint5``; ``indirect: `` prefixes are kept."""
    prefix = "indirect: " if reason.startswith("indirect: ") else ""
    reason = reason.removeprefix("indirect: ")
    match = re.match(r"(joint range|joint speed|torque): (joint\d)", reason)
    if match:
        return f"{prefix}{match.group(1)} of {match.group(2)}"
    return prefix + re.sub(r" at t=.*$", "", re.sub(r"-?\d+\.\d+", "#", reason))
