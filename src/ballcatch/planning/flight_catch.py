"""The matched catch of a free flight: the plate meets the ball with its velocity (eq. 6) and
stops with it (eq. 7-8, or a stop shaped by the joints).

Every strategy ends with one: the direct catch catches the incoming flight from the robot's
state; the indirect and moving catches catch the flight after their rebound from the state
the rebound leaves the arm in; and after a rebound the closed loop catches the flight it
measured (`ballcatch.planning.planner.CatchPlanner.refine_catch`).

Two steps, vectorised where many options are compared:

1. `screen_catches`: for each catch time, the plate pose of eq. (6) (centre r_b along the ball's
   velocity from the ball, normal against it, the least turn from a given rotation), its IK
   configurations (every branch, or only the start's), the joint rates and accelerations that
   move the plate with the ball without turning it, and the quintic from the start state to
   each (a robot at rest may wait and start later), screened for joint ranges, speeds and the
   room to stop; the survivors ranked;
2. `build_catch`: the joint trajectory of one screened configuration (the transfer, then the
   stop), checked fully (`Feasibility.check`) and for the plate keeping clear of the ball.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ballcatch.planning.motion import (
    JointSamples,
    align_many,
    cartesian_stop,
    join,
    joint_quintic,
    joint_stop,
    stop_deceleration,
)
from ballcatch.planning.plan import Contact, ContactKind, Limit, Phase, Rejection
from ballcatch.planning.strategy import COMPLIANT_STOP_DECELERATION, PlanningContext
from ballcatch.planning.trajectory import SampledJointTrajectory
from ballcatch.robot.kinematics import Array

#: Fractions of the lead time a robot at rest may take to approach (it waits before).
LEAD_FRACTIONS = (1.0, 0.8, 0.65, 0.5, 0.4, 0.3)


@dataclass(frozen=True)
class JointStart:
    """Where a transfer starts: time t (s) and the joint state (6,) each; ``at_rest`` lets the
    transfer start later than t (the robot waits)."""

    t: float
    q: Array
    qd: Array
    qdd: Array

    @property
    def at_rest(self) -> bool:
        """At rest (a transfer from it may start later). With one start per row (arrays of
        starts, `screen_catches`) never: those are rebound states."""
        if np.ndim(self.t):
            return False
        return bool(np.all(np.abs(self.qd) < 1e-6) and np.all(np.abs(self.qdd) < 1e-6))

    @property
    def state(self) -> tuple[Array, Array, Array]:
        return self.q, self.qd, self.qdd


@dataclass(frozen=True)
class CatchOption:
    """One screened catch: the contact (time, ball state, plate pose, velocity and acceleration:
    the ball's, or a share of them on a compliant mount), the configuration (q, qd, qdd at
    contact), when its transfer starts (s), its peak joint-speed load (transfer and contact)
    and its rank score (higher first)."""

    t: float
    p_ball: Array
    v_ball: Array
    a_ball: Array
    p_plate: Array
    R_plate: Array
    v_plate: Array
    a_plate: Array
    q: Array
    qd: Array
    qdd: Array
    t_start: float
    load: float
    score: float

    def contact(self) -> Contact:
        return Contact(
            kind=ContactKind.CATCH,
            t=self.t,
            p_plate=self.p_plate,
            normal=self.R_plate[:, 2].copy(),
            v_plate=self.v_plate.copy(),
            v_ball=self.v_ball.copy(),
        )


def falling_fast_enough(settings, V: Array) -> Array:
    """Which ball velocities V (M, 3) a catch after a rebound may meet: falling at
    ``min_catch_speed`` or more (and at least 0.1 m/s), (M,) bool."""
    return -V[:, 2] >= max(settings.min_catch_speed, 0.1)


def plate_share(ctx: PlanningContext, V: Array) -> Array:
    """The plate's velocity at a catch as a share of the ball's V (M, 3), (M,): 1 on the
    rigid plate (eq. 6); on a compliant mount the plate is slower by the mount's mismatch
    allowance (`ballcatch.planning.strategy.mount_allowance`), but not slower than it needs
    to brake at the compliant stop's deceleration for ``level_time`` (or the ball's speed, if
    that is less): braking presses the ball on the plate while it turns level, and a ball
    met at rest on a plate tilted by more than the friction cone would roll off first."""
    speed = np.linalg.norm(V, axis=1)
    allowance = ctx.ball.mismatch_allowance
    if not ctx.ball.compliant or allowance <= 0.0:
        return np.ones(len(V))
    least = COMPLIANT_STOP_DECELERATION * ctx.settings.level_time
    plate = np.maximum(speed - allowance, np.minimum(least, speed))
    return plate / np.maximum(speed, 1e-12)


def catch_poses(ctx: PlanningContext, P: Array, V: Array, R_from: Array) -> tuple[Array, Array]:
    """Eq. (6) for ball centres P (M, 3) moving at V (M, 3): plate centres (M, 3) r_b along the
    velocity from the ball and rotations (M, 3, 3) with the normal against it, each the least
    turn from R_from ((3, 3), or one per row (M, 3, 3))."""
    direction = V / np.linalg.norm(V, axis=1, keepdims=True)
    return P + ctx.ball.radius * direction, align_many(R_from, -direction)


def screen_catches(
    ctx: PlanningContext,
    strategy: str,
    start: JointStart | list[JointStart],
    times: Array,
    P: Array,
    V: Array,
    A: Array,
    R_from: Array,
    same_branch: bool,
    phase: Phase,
    clearance: tuple[Callable[[Array, Array], Array], Array | float, float] | None = None,
    rank_by_score: bool = True,
    owner: Array | None = None,
    rejections_per_start: bool = False,
) -> tuple[list[list[CatchOption]], list[Rejection | None]]:
    """Screen the catches at ``times`` (M,) of a flight with ball states P, V, A (M, 3).

    Args:
        start: the state the transfer starts from; or several (then ``owner`` (M,) says which
            each time row starts from: the second contacts of many first contacts at once).
        R_from: the plate rotation the catch orientation turns least from ((3, 3), or (M, 3, 3)).
        same_branch: only the IK branch of the start's q (the arm cannot change branch on the
            way, e.g. between two contacts a fraction of a second apart), else every branch.
        phase: the phase the transfer is (for the rejections).
        clearance: ``(ball_at, t_from, settle)`` to screen the transfers for the plate keeping
            clear of the flying ball (`Feasibility.screen_clearance`): ``ball_at(t, row)``
            gives ball centres (n, 3) at times (n,) for time rows (n,); t_from per start or
            common. None: no clearance screen.
        rank_by_score: order each time's options by the exact w_j + w_d (the paper's
            criteria), else by the joint-speed load they leave.
        rejections_per_start: report one rejection per start (of its least bad
            configuration, None where one passed) instead of one per time.

    Returns:
        per time, its options that pass the screens, best first, and per time (or per start)
        the rejection of its least bad configuration (None where an option passed).
    """
    M = len(times)
    starts = start if isinstance(start, list) else [start]
    owner = np.zeros(M, dtype=int) if owner is None else np.asarray(owner, dtype=int)
    start_q = np.array([x.q for x in starts])
    P_plate, R_plate = catch_poses(ctx, P, V, R_from)
    if same_branch:
        branch = ctx.robot.branch_of(start_q)[owner]
        Q, valid = ctx.configurations_on_branch(P_plate, R_plate, branch, start_q[owner])
        Q, valid = Q[:, None], valid[:, None]
    else:
        Q, valid = ctx.configurations(P_plate, R_plate, start_q[owner])
    valid &= ctx.inside_region(P_plate)[:, None]
    options: list[list[CatchOption]] = [[] for _ in range(M)]
    rejections: list[Rejection | None] = [None] * (len(starts) if rejections_per_start else M)
    if not rejections_per_start:
        for i in np.flatnonzero(~valid.any(axis=1)):
            rejections[i] = Rejection(strategy, Limit.UNREACHABLE, Phase.CATCH, t=float(times[i]))
    flat = np.argwhere(valid)
    if not len(flat):
        if rejections_per_start:
            rejections = [
                Rejection(strategy, Limit.UNREACHABLE, Phase.CATCH, t=x.t) for x in starts
            ]
        return options, rejections
    rows, cols = flat[:, 0], flat[:, 1]
    q_c = Q[rows, cols]
    share = plate_share(ctx, V)  # eq. (6): with the ball; on a compliant mount slower
    V_plate, A_plate = V * share[:, None], A * share[:, None]
    screen = _screen_configurations(
        ctx, starts, owner[rows], times[rows], rows, q_c, V_plate[rows], A_plate[rows], clearance
    )
    ok = screen.passed(ctx.settings.speed_margin)
    scores = np.where(ok, -screen.load, -np.inf)
    if rank_by_score and ok.any():  # the paper's criteria among those within the limits
        scores[ok] = np.array([ctx.table_model.score(q) for q in q_c[ok]])
    R_config = np.zeros((len(rows), 3, 3))
    if ok.any():
        R_config[ok] = ctx.robot.fk(q_c[ok])[1]  # with a free turn, not the least-turn rotation
    for m in np.flatnonzero(ok):
        i = int(rows[m])
        options[i].append(
            CatchOption(
                t=float(times[i]),
                p_ball=P[i],
                v_ball=V[i],
                a_ball=A[i],
                p_plate=P_plate[i],
                R_plate=R_config[m],
                v_plate=V_plate[i],
                a_plate=A_plate[i],
                q=q_c[m],
                qd=screen.qd[m],
                qdd=screen.qdd[m],
                t_start=float(screen.t_start[m]),
                load=float(screen.load[m]),
                score=float(scores[m]),
            )
        )
    for i in range(M):
        options[i].sort(key=lambda o: -o.score)
    if rejections_per_start:
        row_owner = owner[rows]
        for k, x in enumerate(starts):
            mine = row_owner == k
            if ok[mine].any():
                continue
            rejections[k] = (
                screen.worst(ctx, strategy, float(x.t), mine, phase)
                if mine.any()
                else Rejection(strategy, Limit.UNREACHABLE, Phase.CATCH, t=float(x.t))
            )
        return options, rejections
    for i in range(M):
        if not options[i] and rejections[i] is None:
            rejections[i] = screen.worst(ctx, strategy, float(times[i]), rows == i, phase)
    return options, rejections


@dataclass(frozen=True)
class _ConfigurationScreen:
    """What `screen_catches` found of each catch configuration (n,): a finite joint rate, the
    room to stop (with and without the range margin), a transfer inside the joint limits, the
    joint-speed load (of the transfer and the contact), the plate clear of the ball, the
    transfer's start time, and the configuration's joint rates and accelerations (n, n_joints)."""

    finite: Array
    room: Array
    in_range: Array
    inside: Array
    load: Array
    contact_load: Array
    clear: Array
    t_start: Array
    qd: Array
    qd_safe: Array
    qdd: Array

    def passed(self, speed_margin: float) -> Array:
        """(n,) bool: the configurations that pass every screen."""
        return self.finite & self.inside & self.room & (self.load <= speed_margin) & self.clear

    def worst(self, ctx, strategy: str, t: float, mine: Array, phase: Phase) -> Rejection:
        """The rejection of the least bad configuration among ``mine`` (n,) bool."""
        return _worst(
            ctx, strategy, t, self.finite[mine], self.room[mine], self.in_range[mine],
            self.inside[mine], self.load[mine], self.contact_load[mine], self.qd_safe[mine],
            self.clear[mine], phase,
        )  # fmt: skip


def _screen_configurations(
    ctx: PlanningContext,
    starts: list[JointStart],
    row_owner: Array,
    row_times: Array,
    rows: Array,
    q_c: Array,
    V_plate: Array,
    A_plate: Array,
    clearance: tuple[Callable[[Array, Array], Array], Array | float, float] | None,
) -> _ConfigurationScreen:
    """The screens of catch configurations q_c (n, n_joints) met at ``row_times`` (n,) with
    plate velocities and accelerations (n, 3), each from its start ``starts[row_owner]``:
    the cheap ones (joint rates, room to stop, contact load) for all, the transfer and the
    clearance only for those the cheap ones leave."""
    feas = ctx.feasibility
    n = len(q_c)
    zeros = np.zeros((n, 3))
    qd_c, contact_load = feas.joint_rates(q_c, np.concatenate([V_plate, zeros], axis=1))
    finite = np.all(np.isfinite(qd_c), axis=1)
    speed = np.linalg.norm(V_plate, axis=1)
    qd_safe = np.where(finite[:, None], qd_c, 0.0)
    room = feas.catch_room(q_c, qd_safe, speed / stop_limit(ctx))
    # (for the rejections: where only the range margin takes the room)
    in_range = feas.stop_room(q_c, qd_safe, speed / stop_limit(ctx))
    load = contact_load.copy()
    inside = np.zeros(n, dtype=bool)
    t_start = np.array([starts[o].t for o in row_owner])
    clear = np.ones(n, dtype=bool)
    qdd_c = np.zeros_like(q_c)
    live = np.flatnonzero(finite & room & (contact_load <= ctx.settings.speed_margin))
    if len(live):
        accel = np.concatenate([A_plate[live], zeros[live]], axis=1)
        qdd_c[live] = feas.joint_accelerations(q_c[live], qd_c[live], accel)
        ends = (q_c[live], qd_c[live], qdd_c[live])
        who = row_owner[live]
        if len(starts) == 1:
            from_start = starts[0]
        else:  # one start per row, none at rest
            from_start = JointStart(
                np.array([starts[o].t for o in who]),
                *(np.array([getattr(starts[o], f) for o in who]) for f in ("q", "qd", "qdd")),
            )
        transfer = transfer_screen(ctx, from_start, row_times[live], ends)
        t_start[live] = transfer.t_start
        load[live] = np.maximum(transfer.load, contact_load[live])
        inside[live] = transfer.inside
        if clearance is not None:
            ball_at, t_from, settle = clearance
            t_from = np.broadcast_to(np.asarray(t_from, dtype=float), (len(starts),))[who]
            time_rows = rows[live]
            clear[live] = feas.screen_clearance(
                transfer, lambda t, k: ball_at(t, time_rows[k]), t_from, row_times[live], settle
            )
    return _ConfigurationScreen(
        finite, room, in_range, inside, load, contact_load, clear, t_start, qd_c, qd_safe, qdd_c
    )


@dataclass(frozen=True)
class TransferScreen:
    """`transfer_screen` per end state: when its quintic starts (s), its peak joint-speed load,
    whether it stays inside the joint ranges, and its samples (times (k, S), q (k, S, 6))."""

    t_start: Array
    load: Array
    inside: Array
    times: Array
    q: Array


def transfer_screen(
    ctx: PlanningContext,
    start: JointStart,
    t_end: Array,
    ends: tuple[Array, Array, Array],
    samples: int = 16,
) -> TransferScreen:
    """The best joint quintic from ``start`` to each end state (three (k, 6)) reached at t_end
    (k,). A robot at rest may wait and take a fraction of the lead time (`LEAD_FRACTIONS`,
    none shorter than ``min_approach``): a quintic stretched over a long lead must swing back
    to arrive with a contact's joint rates and may leave the joint range doing so; a shorter
    one starting later does not. The best is one inside the ranges with the least load."""
    s = ctx.settings
    k = len(t_end)
    fractions = np.array(LEAD_FRACTIONS if start.at_rest else (1.0,))
    t_begin = np.asarray(start.t, dtype=float)
    F = len(fractions)
    lead = np.asarray(t_end, dtype=float) - t_begin
    duration = fractions[:, None] * lead[None, :]
    usable = np.where(fractions[:, None] == 1.0, duration > 1e-3, duration >= s.min_approach)
    t0 = t_end[None, :] - np.where(usable, duration, np.maximum(lead, 1e-3)[None, :])
    screen = ctx.feasibility.screen(
        t0.ravel(),
        np.tile(t_end, F),
        start.state,
        tuple(np.tile(x, (F, 1)) for x in ends),
        samples,
    )
    load = np.where(usable, screen.load.reshape(F, k), np.inf)
    inside = screen.inside.reshape(F, k) & usable
    best = np.argmin(np.where(inside, load, load + 1e6), axis=0)
    cols = np.arange(k)
    return TransferScreen(
        t_start=t0[best, cols],
        load=load[best, cols],
        inside=inside[best, cols],
        times=screen.times.reshape(F, k, samples)[best, cols],
        q=screen.q.reshape(F, k, samples, 6)[best, cols],
    )


def _worst(
    ctx, strategy, t, finite, room, in_range, inside, load, contact_load, qd, clear, phase
) -> Rejection:
    """The rejection of a catch time none of whose configurations passed: that of the
    configuration that came closest (the least joint-speed load); ``qd``: the contact joint
    rates per configuration; ``room``: room to stop with the range margin kept at the catch
    and at rest (`Feasibility.catch_room`), ``in_range``: within the bare ranges. A
    configuration without room is never transfer-screened (``inside`` False): its room is
    named first."""
    s = ctx.settings
    if not finite.any():
        return Rejection(strategy, Limit.SINGULAR, Phase.CATCH, t=t)
    k = int(np.argmin(np.where(finite, load, np.inf)))
    if contact_load[k] > s.speed_margin:
        return Rejection(
            strategy, Limit.JOINT_SPEED, Phase.CATCH, int(ctx.feasibility.fastest_joint(qd[k])),
            t, float(contact_load[k]), 1.0,
        )  # fmt: skip
    if not room[k]:
        limit = Limit.RANGE_MARGIN if in_range[k] else Limit.JOINT_RANGE
        return Rejection(strategy, limit, Phase.STOP, t=t)
    if not inside[k]:
        return Rejection(strategy, Limit.JOINT_RANGE, phase, t=t)
    if load[k] > s.speed_margin:
        return Rejection(strategy, Limit.JOINT_SPEED, phase, t=t, value=float(load[k]), bound=1.0)
    if not clear[k]:
        return Rejection(strategy, Limit.HITS_BALL, phase, t=t)
    return Rejection(strategy, Limit.JOINT_RANGE, phase, t=t)


@dataclass(frozen=True)
class BuiltCatch:
    """A built and checked catch: the joint trajectory from the plan's start to the plate at
    rest with the ball, the catching contact, and when the plate is at rest (s)."""

    joints: SampledJointTrajectory
    contact: Contact
    t_rest: float
    margin: float


def stop_limit(ctx: PlanningContext) -> float:
    """|a_e| at most of a stop after a catch, m/s^2: the paper's ``deceleration``; on a
    compliant mount no more than the stroke was budgeted for
    (`ballcatch.planning.strategy.COMPLIANT_STOP_DECELERATION`)."""
    if ctx.ball.compliant:
        return min(ctx.settings.deceleration, COMPLIANT_STOP_DECELERATION)
    return ctx.settings.deceleration


def stop_variants(ctx: PlanningContext, option: CatchOption) -> list[tuple[str, float]]:
    """The stops tried after the catch of ``option``, in order: each shape of ``stop_shapes``;
    a Cartesian one first with the gentle deceleration that makes it last ``min_stop_time``,
    then with the paper's |a_e| if that differs. Each is (shape, |a_e| m/s^2)."""
    s = ctx.settings
    speed = float(np.linalg.norm(option.v_plate))
    gentle = float(stop_deceleration(speed, stop_limit(ctx), s.min_stop_time))
    # the gentle stop goes further: not worth building if a joint would leave its range on
    # the way (the cheap room check of `Feasibility.stop_room`)
    room = ctx.feasibility.catch_room(option.q[None], option.qd[None], speed / gentle)[0]
    variants: list[tuple[str, float]] = []
    for shape in s.stop_shapes:
        if shape == "cartesian":
            if room or gentle >= stop_limit(ctx) - 1e-9:
                variants.append((shape, gentle))
            if gentle < stop_limit(ctx) - 1e-9:
                variants.append((shape, stop_limit(ctx)))
        else:
            variants.append((shape, 0.0))
    return variants


def stop_samples(
    ctx: PlanningContext, option: CatchOption, shape: str, deceleration: float
) -> tuple[JointSamples | str, float]:
    """The stop after the catch of ``option`` in the given shape (``cartesian``: eq. 7-8 at
    |a_e| = ``deceleration`` and the levelling turn; ``joint``: `joint_stop`), and when the
    plate is at rest (s); or why it cannot be mapped."""
    s = ctx.settings
    start = option
    speed = float(np.linalg.norm(start.v_plate))
    if shape == "cartesian":
        stop = cartesian_stop(
            ctx.robot,
            start.q,
            start.qdd,
            start.t,
            (start.p_plate, start.v_plate, start.a_plate),
            start.R_plate,
            deceleration,
            s.level_time,
            s.check_dt,
        )
        t_rest = start.t + speed / deceleration
    else:
        stop = joint_stop(
            ctx.robot, start.q, start.qd, start.qdd, start.t, s.joint_stop_time, s.check_dt
        )
        t_rest = start.t + s.joint_stop_time
    return stop, t_rest


def build_catch(
    ctx: PlanningContext,
    strategy: str,
    start: JointStart,
    option: CatchOption,
    before: list[JointSamples],
    phases: list[tuple[float, Phase]],
    transfer_phase: Phase,
    ball_position: Callable[[Array], Array],
    clear_from: float,
    settle: float = 0.0,
) -> BuiltCatch | Rejection:
    """The trajectory of one screened catch, checked: the pieces ``before`` (from the plan's
    start to start.t), the transfer quintic from ``start`` to the contact, and the stop (each
    of `stop_variants` in turn until one passes).

    Args:
        phases: times and phases of the pieces before (for the rejections); the transfer
            (``transfer_phase``, from start.t) and the stop (from the contact) follow.
        ball_position: the ball centre (m, 3) at times (m,) of the flight being caught, for
            the clearance check from ``clear_from`` to the contact (the full clearance from
            ``settle`` s later: a ball that has just rebounded is still close).
    """
    s = ctx.settings
    feas = ctx.feasibility
    transfer = joint_quintic(
        start.t, option.t_start, option.t, start.state, (option.q, option.qd, option.qdd),
        s.check_dt,
    )  # fmt: skip
    all_phases = [*phases, (start.t, transfer_phase), (option.t, Phase.STOP)]
    last: Rejection | None = None
    for shape, deceleration in stop_variants(ctx, option):
        stop, t_rest = stop_samples(ctx, option, shape, deceleration)
        if isinstance(stop, str):
            limit = Limit.SINGULAR if stop == "singular" else Limit.UNREACHABLE
            last = last or Rejection(strategy, limit, Phase.STOP, t=option.t)
            continue
        kept = feas.ball_kept(stop.times, stop.q, stop.qd, strategy)
        if kept is not None:
            last = last or kept
            continue
        joints = join(*before, transfer, stop)
        rejection = feas.clear_of_ball(
            joints, ball_position, clear_from, option.t, strategy, transfer_phase, settle
        )
        margin = -1.0
        if rejection is None:
            rejection, margin = feas.check_margin(joints, strategy, all_phases)
        if rejection is None:
            return BuiltCatch(joints, option.contact(), t_rest, margin)
        last = last or rejection
    assert last is not None
    return last
