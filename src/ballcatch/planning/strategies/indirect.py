"""The paper's indirect catch (III-C.2b): the ball rebounds off the still plate first, and is
caught on its way down at the second contact.

At the first contact t_r the plate is at rest with the normal of eq. (10), n = -s/|s| with
s = v/|v| + g/|g|, so that under A1 and A2 the ball rebounds straight up at c_r |v|; at the
second contact the plate is level and moves down with the ball (eq. 6 with a vertical
velocity), then stops (eq. 7-8). Three quintic phases: the approach to rest at the rebound
pose; from there, level, to a waiting pose above the second contact and a run-up (the stop
played backwards) that meets the ball with its velocity; the stop.

Candidates: the 10 rebound points of the predicted flight with the highest w_j + w_d (the
paper's rule), with their IK configurations screened for the approach. A build searches the
second contact over downward ball speeds from ``second_contact_speed`` in steps of
``second_contact_step`` (also below the impact height: the plate, out of the way below, may meet
the ball lower than it rebounded; lower contacts need slower joints) and the contact's
configurations (the whole stroke inside the joint ranges); the combination with the least
joint-speed load is built first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field

from ballcatch.config import ConfigModel, Float, strategy_settings
from ballcatch.estimation.impact import vertical_rebound_normal
from ballcatch.planning.candidates import best_scored, candidate_times
from ballcatch.planning.flight_catch import JointStart, transfer_screen
from ballcatch.planning.motion import UP, align, align_many, cartesian_stop, join, joint_quintic
from ballcatch.planning.plan import CatchPlan, Contact, ContactKind, Limit, Phase, Rejection
from ballcatch.planning.strategy import Candidate, Candidates, PlanningContext, Problem, register
from ballcatch.robot.kinematics import Array


@strategy_settings("indirect")
class IndirectSettings(ConfigModel):
    """The indirect catch's settings, ``[planning.indirect]``."""

    second_contact_speed: Float = Field(
        1.0,
        gt=0.0,
        description="slowest downward ball speed at which an indirect catch's second contact "
        "is tried, m/s",
    )
    second_contact_step: Float = Field(
        0.25, gt=0.0, description="the step of that speed from there, m/s"
    )


@dataclass(frozen=True)
class IndirectCandidate(Candidate):
    """A rebound point: the plate pose of eq. (10), the ball at impact, its ideal rebound speed
    u (A1, A2), and the screened rebound configurations with their approach start times."""

    p_plate: Array
    normal: Array
    R_plate: Array
    p_ball: Array
    v_ball: Array
    rebound_speed: float
    configurations: tuple[tuple[Array, float, float], ...] = ()  # (q, t_start, load)


def second_contacts(ctx: PlanningContext, p_impact: Array, u: float, t_r: float) -> list:
    """The second contacts after a vertical rebound at u (m/s) from p_impact at t_r: the ball
    on its way down at speeds from ``second_contact_speed`` in steps of
    ``second_contact_step``, past the impact height until the level plate's stop would end
    lower than ``floor_clearance + min_stop_height``. Each is (t_c, ball centre (3,), ball
    velocity (3,)) with t_c = t_r + (u + w) / g (A1)."""
    s = ctx.settings
    own: IndirectSettings = s.indirect
    g = float(np.linalg.norm(ctx.gravity))
    apex = p_impact[2] + 0.5 * u**2 / g
    contacts = []
    for w in np.arange(min(own.second_contact_speed, u), 2.5 * u, own.second_contact_step):
        tau = (u + w) / g
        ball = p_impact + UP * (u * tau - 0.5 * g * tau**2)
        stop_end = apex - 0.5 * w**2 / g - ctx.ball.radius - 0.5 * w**2 / s.deceleration
        if stop_end < s.floor_clearance + s.min_stop_height:
            break
        contacts.append((t_r + tau, ball, -w * UP))
    return contacts


@register
class IndirectCatch:
    """Rebound off the resting plate, catch on the second contact (module docstring)."""

    name = "indirect"

    def candidates(self, problem: Problem) -> Candidates[IndirectCandidate]:
        ctx, state, prediction = problem.context, problem.state, problem.prediction
        if ctx.ball.compliant:  # its first contact would be a catch, not a rebound
            return Candidates((), (Rejection(self.name, Limit.COMPLIANT, Phase.CANDIDATE),))
        s = ctx.settings
        times = problem.focus(self.name, candidate_times(ctx, prediction, state.t))
        if not len(times):
            return Candidates((), (Rejection(self.name, Limit.NO_TIME, Phase.CANDIDATE),))
        P, V, _ = prediction.state(times)
        normals = np.array([vertical_rebound_normal(v, ctx.gravity) for v in V])
        p_plate = P - ctx.ball.radius * normals
        index, scores = best_scored(ctx, times, p_plate, normals)
        if not len(index):
            return Candidates((), (Rejection(self.name, Limit.REGION, Phase.CANDIDATE),))
        R_now = ctx.robot.fk(state.q)[1]
        R = align_many(R_now, normals[index])
        Q, valid = ctx.robot.ik_batch(p_plate[index], R, reference=state.q)
        start = JointStart(state.t, *state.start)
        items, rejections = [], []
        for m, i in enumerate(index):
            t_r = float(times[i])
            configs = Q[m][valid[m]]
            if not len(configs):
                rejections.append(Rejection(self.name, Limit.UNREACHABLE, Phase.CONTACT, t=t_r))
                continue
            zeros = np.zeros_like(configs)
            approach = transfer_screen(
                ctx, start, np.full(len(configs), t_r), (configs, zeros, zeros)
            )
            t0, load, inside = approach.t_start, approach.load, approach.inside
            usable = inside & (load <= s.speed_margin)
            if not usable.any():
                k = int(np.argmin(load))
                limit = Limit.JOINT_RANGE if not inside[k] else Limit.JOINT_SPEED
                rejections.append(
                    Rejection(self.name, limit, Phase.APPROACH, t=t_r, value=float(load[k]),
                              bound=1.0)
                )  # fmt: skip
                continue
            u = ctx.ball.restitution * float(np.linalg.norm(V[i]))
            items.append(
                IndirectCandidate(
                    t=t_r,
                    score=float(scores[m]),
                    p_plate=p_plate[i],
                    normal=normals[i],
                    R_plate=R[m],
                    p_ball=P[i],
                    v_ball=V[i],
                    rebound_speed=u,
                    configurations=tuple(
                        (configs[k], float(t0[k]), float(load[k])) for k in np.flatnonzero(usable)
                    ),
                )
            )
        return Candidates(items, tuple(rejections))

    def build(self, problem: Problem, candidate: IndirectCandidate) -> CatchPlan | Rejection:
        ctx, state = problem.context, problem.state
        s, feas, robot = ctx.settings, ctx.feasibility, ctx.robot
        t_r, u = candidate.t, candidate.rebound_speed
        p_impact = candidate.p_ball
        g = float(np.linalg.norm(ctx.gravity))
        rest = np.zeros(robot.n_joints)
        options = []  # (load, t_c, t_s, p_c, v_c, R_c, config index, q_s, q_c, qd_c, qdd_c)
        last = Rejection(self.name, Limit.NO_TIME, Phase.CATCH, t=t_r)
        for t_c, ball_c, v_c in second_contacts(ctx, p_impact, u, t_r):
            speed = float(np.linalg.norm(v_c))
            direction = v_c / speed
            t_s = t_c - speed / s.deceleration
            if t_s < t_r + s.min_transfer:
                last = Rejection(self.name, Limit.NO_TIME, Phase.TRANSFER, t=float(t_c))
                continue
            p_c = ball_c + ctx.ball.radius * direction  # eq. (6)
            R_c = align(candidate.R_plate, -direction)
            solutions = robot.ik(p_c, R_c)  # every solution with its 2 pi twins
            Q_c = np.array(solutions) if solutions else np.empty((0, robot.n_joints))
            if not len(Q_c):
                last = Rejection(self.name, Limit.UNREACHABLE, Phase.CATCH, t=float(t_c))
                continue
            k_c = len(Q_c)
            twist = np.tile(np.concatenate([v_c, np.zeros(3)]), (k_c, 1))
            accel = np.tile(np.concatenate([ctx.gravity, np.zeros(3)]), (k_c, 1))
            Qd_c, Qdd_c, load_c = feas.contact_rates(Q_c, twist, accel)
            lift = 0.5 * speed**2 / s.deceleration
            line = p_c + direction * np.linspace(-lift, lift, 9)[:, None]
            R_line = np.broadcast_to(R_c, (9, 3, 3))
            for k in range(k_c):
                if not np.all(np.isfinite(Qd_c[k])) or load_c[k] > s.speed_margin:
                    last = Rejection(self.name, Limit.JOINT_SPEED, Phase.CATCH, t=float(t_c),
                                     value=float(load_c[k]), bound=1.0)  # fmt: skip
                    continue
                Q_line, reachable = robot.follow_path(Q_c[k], line, R_line)
                if not (reachable.all() and robot.within_joint_limits(Q_line).all()):
                    last = Rejection(self.name, Limit.JOINT_RANGE, Phase.CATCH, t=float(t_c))
                    continue
                q_s = Q_line[0]
                run_up = feas.screen(t_s, t_c, (q_s, rest, rest),
                                     (Q_c[k][None], Qd_c[k][None], Qdd_c[k][None]), 25)  # fmt: skip
                if not run_up.inside[0]:
                    last = Rejection(self.name, Limit.JOINT_RANGE, Phase.CATCH, t=float(t_c))
                    continue
                for i, (q0, _t0, load0) in enumerate(candidate.configurations):
                    transfer = feas.screen(t_r, t_s, (q0, rest, rest),
                                           (q_s[None], rest[None], rest[None]), 25)  # fmt: skip
                    if not transfer.inside[0]:
                        last = Rejection(self.name, Limit.JOINT_RANGE, Phase.TRANSFER,
                                         t=float(t_c))  # fmt: skip
                        continue
                    load = max(load0, transfer.load[0], run_up.load[0], load_c[k])
                    options.append((load, t_c, t_s, p_c, v_c, R_c, i, q_s, Q_c[k], Qd_c[k],
                                    Qdd_c[k]))  # fmt: skip
        if not options:
            return last
        options.sort(key=lambda option: option[0])

        def ball_z(times: Array) -> Array:  # the ideal vertical rebound (A1, A2)
            return p_impact[2] + u * (times - t_r) - 0.5 * g * (times - t_r) ** 2

        for option in options[: s.branch_tries]:
            _, t_c, t_s, p_c, v_c, R_c, i, q_s, q_c, qd_c, qdd_c = option
            q_r, t0_r, _ = candidate.configurations[i]
            approach = joint_quintic(state.t, t0_r, t_r, state.start, (q_r, rest, rest),
                                     s.check_dt)  # fmt: skip
            waiting = (q_s, rest, rest)
            transfer = joint_quintic(t_r, t_r, t_s, (q_r, rest, rest), waiting, s.check_dt)
            run_up = joint_quintic(t_s, t_s, t_c, waiting, (q_c, qd_c, qdd_c), s.check_dt)
            stop = cartesian_stop(robot, q_c, qdd_c, t_c, (p_c, v_c, ctx.gravity), R_c,
                                  s.deceleration, s.level_time, s.check_dt)  # fmt: skip
            if isinstance(stop, str):
                last = Rejection(self.name, Limit.UNREACHABLE, Phase.STOP, t=float(t_c))
                continue
            joints = join(approach, transfer, run_up, stop)
            rejection = _clear_below(ctx, self.name, joints, t_r, t_c, ball_z)
            margin = -1.0
            if rejection is None:
                rejection, margin = feas.check_margin(
                    joints, self.name,
                    [(state.t, Phase.APPROACH), (t_r, Phase.TRANSFER), (t_c, Phase.STOP)],
                )  # fmt: skip
            if rejection is not None:
                last = rejection
                continue
            speed = float(np.linalg.norm(v_c))
            rebound = Contact(
                kind=ContactKind.REBOUND,
                t=t_r,
                p_plate=candidate.p_plate,
                normal=candidate.normal,
                v_plate=np.zeros(3),
                v_ball=candidate.v_ball,
                t_out=t_r,  # A2: an instantaneous impact
                v_out=u * UP,
                p_out=p_impact,
            )
            catch = Contact(
                kind=ContactKind.CATCH,
                t=float(t_c),
                p_plate=p_c,
                normal=R_c[:, 2].copy(),
                v_plate=v_c,
                v_ball=v_c,
            )
            return CatchPlan(
                strategy=self.name,
                t_plan=state.t,
                contacts=(rebound, catch),
                t_rest=float(t_c) + speed / s.deceleration,
                joints=joints,
                margin=margin,
            )
        return last


def _clear_below(ctx, name, joints, t_r: float, t_c: float, ball_z) -> Rejection | None:
    """The plate centre stays below the ball centre by r_b (1 mm slack) from shortly after
    the rebound (20 ms) to the second contact."""
    times = joints.times
    flying = (times > t_r + 0.02) & (times < t_c)
    if not flying.any():
        return None
    plate_z = ctx.robot.fk(joints.q[flying])[0][:, 2]
    gap = ball_z(times[flying]) - ctx.ball.radius - plate_z
    if (gap < -1e-3).any():
        hit = times[flying][int(np.argmax(gap < -1e-3))]
        return Rejection(name, Limit.HITS_BALL, Phase.TRANSFER, t=float(hit))
    return None
