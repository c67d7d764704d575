"""The paper's direct catch (III-C.2a): the plate meets the ball at the first contact with the
ball's velocity, its normal against it (eq. 6), and decelerates with it (eq. 7-8).

Candidates are the 10 catch points of the predicted flight with the highest w_j + w_d from the
look-up table (the paper's rule), tried in that order; at each, every IK configuration is
screened (`ballcatch.planning.flight_catch.screen_catches`) and the best ``branch_tries`` by
the exact w_j + w_d are built. The approach is a quintic in joint space from the robot's state
(eq. 9 in joint space: a Cartesian quintic from the ready pose to a catch pose often leaves the
workspace or needs the arm to change IK branch on the way).
"""

from __future__ import annotations

from dataclasses import dataclass

from ballcatch.planning.candidates import best_scored, candidate_times
from ballcatch.planning.flight_catch import (
    BuiltCatch,
    CatchOption,
    JointStart,
    build_catch,
    catch_poses,
    screen_catches,
)
from ballcatch.planning.plan import CatchPlan, Limit, Phase, Rejection
from ballcatch.planning.strategy import Candidate, Candidates, Problem, register


@dataclass(frozen=True)
class DirectCandidate(Candidate):
    """A catch point of the incoming flight and its screened configurations, best first."""

    options: tuple[CatchOption, ...] = ()


@register
class DirectCatch:
    """Catch the ball at the first contact (module docstring)."""

    name = "direct"

    def candidates(self, problem: Problem) -> Candidates[DirectCandidate]:
        ctx, state, prediction = problem.context, problem.state, problem.prediction
        times = problem.focus(self.name, candidate_times(ctx, prediction, state.t))
        if not len(times):
            return Candidates((), (Rejection(self.name, Limit.NO_TIME, Phase.CANDIDATE),))
        P, V, A = prediction.state(times)
        R_now = ctx.robot.fk(state.q)[1]
        p_plate, R_plate = catch_poses(ctx, P, V, R_now)
        index, scores = best_scored(ctx, times, p_plate, R_plate[:, :, 2])
        if not len(index):
            return Candidates((), (Rejection(self.name, Limit.REGION, Phase.CANDIDATE),))
        start = JointStart(state.t, *state.start)
        options, rejections = screen_catches(
            ctx, self.name, start, times[index], P[index], V[index], A[index], R_now,
            same_branch=False, phase=Phase.APPROACH,
        )  # fmt: skip
        items = [
            DirectCandidate(float(times[i]), float(score), tuple(found))
            for i, score, found in zip(index, scores, options, strict=True)
            if found
        ]
        return Candidates(items, tuple(r for r in rejections if r is not None))

    def build(self, problem: Problem, candidate: DirectCandidate) -> CatchPlan | Rejection:
        ctx, state = problem.context, problem.state
        start = JointStart(state.t, *state.start)
        last: Rejection | None = None
        for option in candidate.options[: ctx.settings.branch_tries]:
            built = build_catch(
                ctx, self.name, start, option, [], [], Phase.APPROACH,
                problem.prediction.position, state.t,
            )  # fmt: skip
            if isinstance(built, BuiltCatch):
                return CatchPlan(
                    strategy=self.name,
                    t_plan=state.t,
                    contacts=(built.contact,),
                    t_rest=built.t_rest,
                    joints=built.joints,
                    margin=built.margin,
                )
            last = built
        assert last is not None
        return last
