"""A moving first contact, then a matched catch (beyond the paper; docs/planning.md).

The plate meets the ball moving along the ball's path at the velocity u that takes most of the
ball's velocity away (`ballcatch.impact.plate_for_exit`): the ball leaves with a small chosen
velocity (a little upwards, ``exit_up``, and a little on along the throw, ``exit_forward``),
the plate turns under it and catches it on its way down with its velocity (eq. 6-8). For a
ball sent straight up at w the first contact needs the plate speed
|w z + c_r v| / (1 + c_r): about 0.3-0.45 of the ball's speed for w = 1-2 m/s, where the
direct catch needs all of it and the paper's indirect catch a full rebound whose second
contact is as fast as the first.

Candidates: first-contact times every ``candidate_step`` x every exit velocity x every IK
configuration, screened at once (the contact's joint rates, the approach quintic from the
robot's state, the room to go on moving), ranked by the joint-speed load they leave. A build
takes one and searches its second contact along the predicted flight after the impact
(`ballcatch.impact.separation`) on the same IK branch.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Annotated

import numpy as np
from pydantic import Field, model_validator

from ballcatch.config import Bool, Cap, ConfigModel, Float, Items, invalid, strategy_settings
from ballcatch.impact import Separation, plate_for_exit, separation
from ballcatch.planning.candidates import candidate_times
from ballcatch.planning.flight_catch import (
    BuiltCatch,
    CatchOption,
    JointStart,
    build_catch,
    falling_fast_enough,
    screen_catches,
    transfer_screen,
)
from ballcatch.planning.measures import joint_limit_measure
from ballcatch.planning.motion import align_many, joint_quintic
from ballcatch.planning.plan import CatchPlan, Contact, ContactKind, Limit, Phase, Rejection
from ballcatch.planning.strategy import Candidate, Candidates, Problem, register
from ballcatch.robot.kinematics import Array

UP = np.array([0.0, 0.0, 1.0])
#: The plate is not checked against the ball for this long after it leaves (s): the two are
#: in touch at the separation and part at the rebound's relative speed (2-3 m/s).
SEPARATING = 0.005
#: ... and it keeps ``ball_clearance`` from it only from this long after the separation (s).
REBOUND_SETTLE = 0.03
#: First-contact configurations screened for their approach at a time, least loaded first.
APPROACH_CHUNK = 48
#: First contacts whose second contacts are screened together.
SECOND_CHUNK = 16
#: How much a contact's closeness to the joint ranges' ends (1 - w_j, eq. 4) weighs against
#: its joint-speed load when candidates are ranked.
RANGE_WEIGHT = 0.5


ExitUp = Annotated[Float, Field(ge=0.0), Cap(50.0)]
ExitForward = Annotated[Float, Field(ge=-50.0, le=50.0)]


@strategy_settings("moving")
class MovingSettings(ConfigModel):
    """The moving first contact's settings, ``[planning.moving]``."""

    refinable_transfer: Float = Field(
        0.16,
        ge=0.0,
        description="least time from a moving rebound to the catch, s: time for the closed "
        "loop to measure the rebound; a catch sooner than catching.rebound_settle + the budget "
        "+ replan_cutoff after it is not refined and relies on the impact model",
    )
    rebound_step: Float = Field(
        0.01,
        ge=1e-4,
        description="sampling of the moving first contact's times along the flight, s",
    )
    exit_up: Annotated[tuple[ExitUp, ...], Items()] = Field(
        (1.0, 1.5, 2.0),
        description="upward speeds of the ball after a moving first contact, m/s",
    )
    exit_forward: Annotated[tuple[ExitForward, ...], Items()] = Field(
        (0.0, 0.15),
        description="its horizontal speeds on along the throw's horizontal direction "
        "(negative: back towards the thrower), m/s; a little forward speed left to the ball "
        "often asks less of the plate than none (docs/planning.md)",
    )
    diverse_candidates: Bool = Field(
        True,
        description="take first contacts exit velocity by exit velocity in turn, spread in "
        "time, instead of the least joint-speed loads first (these cluster: the least loaded "
        "first contacts may all send the ball where no catch is possible)",
    )

    @model_validator(mode="after")
    def _speeds(self) -> MovingSettings:
        for name in ("exit_up", "exit_forward"):
            if not getattr(self, name):
                invalid("must hold at least one speed", name)
        return self


@dataclass(frozen=True)
class MovingCandidate(Candidate):
    """A screened first contact: ball and plate state at t, the exit velocity aimed for, the
    configuration (q, qd, qdd at t), when its approach starts (s) and its joint-speed load."""

    p_ball: Array
    v_ball: Array
    v_exit: Array
    p_plate: Array
    R_plate: Array
    v_plate: Array
    q: Array
    qd: Array
    qdd: Array
    t_start: float
    load: float
    separated: Separation | None = None
    flight: object | None = None  # the predicted flight after the impact (a BallPrediction)
    options: tuple[CatchOption, ...] = ()  # its screened second contacts, best first


def exit_velocities(ctx, V: Array) -> Array:
    """The exit velocities (N, E, 3) tried for incoming velocities V (N, 3): every combination
    of ``exit_up`` and ``exit_forward`` (along the throw's horizontal direction)."""
    s = ctx.settings
    horizontal = V * np.array([1.0, 1.0, 0.0])
    size = np.linalg.norm(horizontal, axis=1, keepdims=True)
    along = np.where(size > 1e-9, horizontal / np.maximum(size, 1e-12), 0.0)
    grid = [(w, f) for f in s.moving.exit_forward for w in s.moving.exit_up]
    return np.stack([w * UP + f * along for w, f in grid], axis=1)


@register
class MovingFirstContact:
    """Rebound off a moving plate into a slow flight, then catch it (module docstring)."""

    name = "moving"

    def candidates(self, problem: Problem) -> Candidates[MovingCandidate]:
        ctx, state, prediction = problem.context, problem.state, problem.prediction
        if ctx.ball.compliant:  # its first contact would be a catch, not a rebound
            return Candidates((), (Rejection(self.name, Limit.COMPLIANT, Phase.CANDIDATE),))
        s, feas, robot = ctx.settings, ctx.feasibility, ctx.robot
        times = candidate_times(ctx, prediction, state.t, s.moving.rebound_step)
        times = problem.focus(self.name, times)
        if not len(times):
            return Candidates((), (Rejection(self.name, Limit.NO_TIME, Phase.CANDIDATE),))
        P, V, _ = prediction.state(times)
        exits = exit_velocities(ctx, V)
        N, E = exits.shape[:2]
        V_in = np.broadcast_to(V[:, None], (N, E, 3))
        U, n = plate_for_exit(V_in, exits, ctx.ball.rebound_restitution)
        p_plate = P[:, None] - ctx.ball.radius * n
        flat = (N * E, 3)
        p_plate, n, U = p_plate.reshape(flat), n.reshape(flat), U.reshape(flat)
        t_all = np.repeat(times, E)
        inside = ctx.inside_region(p_plate)
        if not inside.any():
            return Candidates((), (Rejection(self.name, Limit.REGION, Phase.CANDIDATE),))
        sel = np.flatnonzero(inside)
        R_now = robot.fk(state.q)[1]
        R = align_many(R_now, n[sel])
        Q, valid = ctx.configurations(p_plate[sel], R, state.q)
        rows, cols = np.nonzero(valid)
        if not len(rows):
            return Candidates((), (Rejection(self.name, Limit.UNREACHABLE, Phase.CONTACT),))
        q = Q[rows, cols]
        U_rows = U[sel][rows]
        twist = np.concatenate([U_rows, np.zeros((len(rows), 3))], axis=1)
        qd, contact_load = feas.joint_rates(q, twist)
        t_c = t_all[sel][rows]
        finite = np.all(np.isfinite(qd), axis=1)
        qd = np.where(finite[:, None], qd, 0.0)
        speed = np.linalg.norm(U_rows, axis=1)
        room = feas.stop_room(q, qd, speed / s.deceleration)  # the plate goes on at u a moment
        load = contact_load.copy()
        approach_inside = np.zeros(len(rows), dtype=bool)
        t0 = np.full(len(rows), state.t)
        qdd = np.zeros_like(qd)
        live = np.flatnonzero(finite & room & (contact_load <= s.speed_margin))
        # the approach screen in chunks, least loaded contacts first, until enough pass (the
        # rest would rank below them anyway); or, diverse, a few of each exit velocity at once
        live = live[np.argsort(contact_load[live], kind="stable")]
        start = JointStart(state.t, *state.start)
        pose_of = sel[rows]
        if s.moving.diverse_candidates:
            # a few times as many contacts of every exit velocity as will be built of each,
            # least loaded first but spread in time (neighbours differ little), screened at once
            live = _spread(live, pose_of % E, t_c, 4 * (-(-s.candidates // E) + 1),
                           s.candidate_spacing)  # fmt: skip
        passed: set[int] = set()
        step = max(1, len(live)) if s.moving.diverse_candidates else APPROACH_CHUNK
        for first in range(0, len(live), step):
            chunk = live[first : first + step]
            # constant plate velocity through the contact: joint accelerations -J^-1 J-dot qd
            qdd[chunk] = feas.joint_accelerations(q[chunk], qd[chunk])
            approach = transfer_screen(ctx, start, t_c[chunk], (q[chunk], qd[chunk], qdd[chunk]))
            t0[chunk] = approach.t_start
            load[chunk] = np.maximum(approach.load, contact_load[chunk])
            approach_inside[chunk] = approach.inside
            good = chunk[approach.inside & (load[chunk] <= s.speed_margin)]
            passed.update(int(pose_of[k]) for k in good)
            if len(passed) >= s.candidates:
                break
        ok = finite & approach_inside & room & (load <= s.speed_margin)
        if not ok.any():
            k = int(np.argmin(np.where(finite, load, np.inf)))
            rejection = _screen_rejection(
                self.name, s, k, finite, approach_inside, room, load, contact_load,
                int(feas.fastest_joint(qd[k])), t_c,
            )  # fmt: skip
            return Candidates((), (rejection,))
        # rank by the joint-speed load, and keep away from the joint ranges' ends (the paper's
        # w_j): a contact near a limit leaves the arm no room to follow a ball off its plan
        w_j = joint_limit_measure(q, robot.joint_limits)
        rank = load + RANGE_WEIGHT * (1.0 - w_j)
        order = _ranked(
            sel[rows], ok, rank, t_c, E, s.candidate_spacing, s.moving.diverse_candidates
        )
        pose = sel[rows]
        items = []
        exits_flat = exits.reshape(flat)
        for k in order[: s.candidates]:
            i = int(pose[k])
            time_index = i // E
            items.append(
                MovingCandidate(
                    t=float(t_c[k]),
                    score=1.0 - float(load[k]),
                    p_ball=P[time_index],
                    v_ball=V[time_index],
                    v_exit=exits_flat[i],
                    p_plate=p_plate[i],
                    R_plate=robot.fk(q[k])[1],
                    v_plate=U[i],
                    q=q[k],
                    qd=qd[k],
                    qdd=qdd[k],
                    t_start=float(t0[k]),
                    load=float(load[k]),
                )
            )
        return self._with_second_contacts(problem, items)

    def _with_second_contacts(self, problem: Problem, items: list) -> Candidates:
        """The screened first contacts with their second contacts screened too, all at once
        (`screen_catches` with one start per first contact), in chunks of ``SECOND_CHUNK``:
        only those that can be caught again are kept, ordered by the peak load of both."""
        ctx = problem.context
        kept, rejections = [], []
        for first in range(0, len(items), SECOND_CHUNK):
            chunk = [self._separate(problem, c) for c in items[first : first + SECOND_CHUNK]]
            rows = [
                (k, catch_times(ctx, c.flight, float(c.separated.t))) for k, c in enumerate(chunk)
            ]
            rows = [(k, times) for k, times in rows if len(times)]
            if not rows:
                continue
            owner = np.concatenate([np.full(len(times), k) for k, times in rows])
            times = np.concatenate([times for _, times in rows])
            states = [chunk[k].flight.state(t) for k, t in rows]
            P, V, A = (np.concatenate([x[i] for x in states]) for i in range(3))
            starts = [JointStart(c.t, c.q, c.qd, c.qdd) for c in chunk]
            R_from = np.array([chunk[k].R_plate for k in owner])
            clear_from = np.array([float(c.separated.t) + SEPARATING for c in chunk])

            def ball_at(t: Array, row: Array, chunk=chunk, owner=owner) -> Array:
                out = np.empty((len(t), 3))
                for k in np.unique(owner[row]):
                    mine = owner[row] == k
                    out[mine] = chunk[k].flight.position(t[mine])
                return out

            options, found = screen_catches(
                ctx, self.name, starts, times, P, V, A, R_from, same_branch=True,
                phase=Phase.TRANSFER, clearance=(ball_at, clear_from, REBOUND_SETTLE),
                rank_by_score=False, owner=owner, rejections_per_start=True,
            )  # fmt: skip
            by_first: dict[int, list[CatchOption]] = {}
            for row, group in enumerate(options):
                by_first.setdefault(int(owner[row]), []).extend(group)
            for k, c in enumerate(chunk):
                catches = sorted(by_first.get(k, []), key=lambda o: (o.load, o.t))
                if catches:
                    kept.append(dataclasses.replace(c, options=tuple(catches)))
                elif found[k] is not None:
                    rejections.append(found[k])
        limits = ctx.robot.joint_limits
        kept.sort(
            key=lambda c: (
                max(c.load, c.options[0].load)
                + RANGE_WEIGHT * (2.0 - joint_limit_measure(c.q, limits)
                                  - joint_limit_measure(c.options[0].q, limits)),
                c.t,
            )
        )  # fmt: skip
        return Candidates(kept, tuple(rejections))

    def _separate(self, problem: Problem, candidate: MovingCandidate) -> MovingCandidate:
        """The candidate with its predicted separation and flight after the impact."""
        sep = self.separation(problem, candidate)
        after = problem.prediction.restarted(float(sep.t), sep.position, sep.velocity)
        return dataclasses.replace(candidate, separated=sep, flight=after)

    def separation(self, problem: Problem, candidate: MovingCandidate) -> Separation:
        ctx = problem.context
        return separation(
            candidate.t,
            candidate.p_ball,
            candidate.v_ball,
            candidate.v_plate,
            candidate.R_plate[:, 2],
            ctx.ball.rebound_restitution,
            ctx.ball.contact_time,
            ctx.gravity,
        )

    def build(self, problem: Problem, candidate: MovingCandidate) -> CatchPlan | Rejection:
        ctx, state, prediction = problem.context, problem.state, problem.prediction
        s = ctx.settings
        if not candidate.options:  # not screened with the others: do it now
            screened = self._with_second_contacts(problem, [candidate])
            if not screened.items:
                return screened.rejections[0]
            candidate = screened.items[0]
        sep, after, found = candidate.separated, candidate.flight, candidate.options
        start = JointStart(candidate.t, candidate.q, candidate.qd, candidate.qdd)
        clear_from = float(sep.t) + SEPARATING
        approach = joint_quintic(
            state.t, candidate.t_start, candidate.t, state.start,
            (candidate.q, candidate.qd, candidate.qdd), s.check_dt,
        )  # fmt: skip
        rebound = Contact(
            kind=ContactKind.REBOUND,
            t=candidate.t,
            p_plate=candidate.p_plate,
            normal=candidate.R_plate[:, 2].copy(),
            v_plate=candidate.v_plate,
            v_ball=candidate.v_ball,
            t_out=float(sep.t),
            v_out=sep.velocity,
            p_out=sep.position,
        )
        last: Rejection | None = None
        for option in found[: s.branch_tries]:
            built = build_catch(
                ctx, self.name, start, option, [approach], [(state.t, Phase.APPROACH)],
                Phase.TRANSFER, after.position, clear_from, REBOUND_SETTLE,
            )  # fmt: skip
            if isinstance(built, BuiltCatch):
                approach_clear = ctx.feasibility.clear_of_ball(
                    built.joints, prediction.position, state.t, candidate.t, self.name,
                    Phase.APPROACH,
                )  # fmt: skip
                if approach_clear is not None:
                    last = approach_clear
                    continue
                return CatchPlan(
                    strategy=self.name,
                    t_plan=state.t,
                    contacts=(rebound, built.contact),
                    t_rest=built.t_rest,
                    joints=built.joints,
                    margin=built.margin,
                )
            last = built
        assert last is not None
        return last


def _spread(order: Array, group: Array, t: Array, count: int, spacing: float) -> Array:
    """Of the indices ``order`` (best first), up to ``count`` per group (group (n,) by index),
    spread in time: the best of each ``spacing`` s slot of times t (n,), slots best first."""
    if not len(order):
        return order
    slot = np.floor(t[order] / spacing).astype(np.int64)
    key = group[order].astype(np.int64) * (1 << 32) + slot
    _, first = np.unique(key, return_index=True)  # the best of each (group, slot)
    best = np.sort(first)  # back in the order given
    groups = group[order][best]
    rank = np.zeros(len(best), dtype=int)
    for g in np.unique(groups):
        mine = groups == g
        rank[mine] = np.arange(mine.sum())
    return order[best[rank < count]]


def _ranked(
    pose: Array, ok: Array, load: Array, t_c: Array, E: int, spacing: float, diverse: bool
) -> list:
    """The order in which screened first contacts are built: the best configuration of each
    (time, exit velocity), least loaded first; with ``diverse``, exit velocities taken in turn
    instead (each one's next best, at least ``spacing`` apart in time within an exit: the least
    loaded first contacts may all send the ball where no catch is possible, another exit may
    not; the oracle searches so)."""
    best: dict[int, int] = {}
    for k in np.flatnonzero(ok):
        if pose[k] not in best or load[k] < load[best[pose[k]]]:
            best[pose[k]] = int(k)
    if not diverse:
        return sorted(best.values(), key=lambda k: (load[k], t_c[k]))
    by_exit: dict[int, list[int]] = {}
    for k in sorted(best.values(), key=lambda k: (load[k], t_c[k])):
        chosen = by_exit.setdefault(int(pose[k]) % E, [])
        if all(abs(t_c[k] - t_c[j]) >= spacing - 1e-9 for j in chosen):
            chosen.append(k)
    groups = sorted(by_exit.values(), key=lambda g: load[g[0]])
    order = []
    for rank in range(max(len(g) for g in groups)):
        order.extend(g[rank] for g in groups if rank < len(g))
    return order


def catch_times(ctx, flight, t_from: float) -> Array:
    """Catch times along a flight that starts at t_from (s): every ``catch_step`` from
    ``refinable_transfer`` after it, where the ball comes down (at ``min_catch_speed`` or
    more) high enough for the plate to stop with it ``min_stop_height`` above
    ``floor_clearance``."""
    s = ctx.settings
    first = max(s.min_transfer, s.moving.refinable_transfer)
    times = np.arange(t_from + first, t_from + 1.2, s.catch_step)
    horizon = getattr(flight, "horizon", None)
    if horizon is not None:
        times = times[times <= flight.t0 + horizon - 1e-9]
    if not len(times):
        return times
    P, V, _ = flight.state(times)
    speed = np.linalg.norm(V, axis=1)
    stop_end = P[:, 2] - ctx.ball.radius - 0.5 * speed**2 / s.deceleration
    high_enough = stop_end >= s.floor_clearance + s.min_stop_height
    return times[falling_fast_enough(s, V) & high_enough]


def _screen_rejection(
    name, s, k, finite, inside, room, load, contact_load, fastest: int, t_c
) -> Rejection:
    """The rejection of the first contact that came closest (row k); ``fastest``: its joint
    nearest the speed limit at the contact."""
    t = float(t_c[k])
    if not finite[k]:
        return Rejection(name, Limit.SINGULAR, Phase.CONTACT, t=t)
    if contact_load[k] > s.speed_margin:
        return Rejection(
            name, Limit.JOINT_SPEED, Phase.CONTACT, fastest, t, float(contact_load[k]),
            1.0,
        )  # fmt: skip
    if not inside[k]:
        return Rejection(name, Limit.JOINT_RANGE, Phase.APPROACH, t=t)
    if load[k] > s.speed_margin:
        return Rejection(
            name, Limit.JOINT_SPEED, Phase.APPROACH, t=t, value=float(load[k]), bound=1.0
        )
    return Rejection(name, Limit.JOINT_RANGE, Phase.TRANSFER, t=t)


def _closest(rejections: list, name: str, t: float) -> Rejection:
    found = [r for r in rejections if r is not None]
    if not found:
        return Rejection(name, Limit.NO_TIME, Phase.CATCH, t=t)
    speed = [r for r in found if r.excess is not None]
    return min(speed, key=lambda r: r.excess) if speed else found[0]
