"""The catch planner: strategies in order, each one's candidates in order, until a plan is found
or the work limit is reached; and the re-planning of the catch after a rebound.

The paper's rule (III-C.2) is the strategy set ``paper``: direct catches first, then indirect
ones, else no catch. The default set puts the moving first contact between them. The work of a
planning call is bounded deterministically: each strategy builds at most ``max_builds`` of its
screened candidates (`ballcatch.planning.strategy`), whatever the machine, so that a plan's
content does not depend on how fast it was computed; the closed loop gives the planner a fixed
budget of simulated time (`ballcatch.control.catcher`).
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from ballcatch.config import PlanningConfig, ScenarioConfig
from ballcatch.estimation.prediction import BallPrediction
from ballcatch.planning.flight_catch import (
    BuiltCatch,
    JointStart,
    build_catch,
    falling_fast_enough,
    screen_catches,
)
from ballcatch.planning.lut import ManipulabilityTable
from ballcatch.planning.plan import CatchPlan, Limit, Phase, Rejection, RobotState, no_catch
from ballcatch.planning.strategies import make_strategies
from ballcatch.planning.strategy import CatchStrategy, PlanningContext, Problem
from ballcatch.robot import DynamicsModel, Robot


class CatchPlanner:
    """Plans catches with a sequence of strategies (module docstring).

    Args:
        context: robot, table, dynamics model, settings, ball model.
        strategies: the strategies in the order tried (default: those the settings name).
    """

    def __init__(
        self, context: PlanningContext, strategies: Sequence[CatchStrategy[Any]] | None = None
    ) -> None:
        self.context = context
        self.strategies = (
            list(strategies) if strategies is not None else make_strategies(context.settings)
        )

    @classmethod
    def from_config(
        cls,
        cfg: ScenarioConfig,
        robot: Robot,
        table: ManipulabilityTable,
        dynamics: DynamicsModel,
        settings: PlanningConfig | None = None,
    ) -> CatchPlanner:
        """The planner of a scenario (``[planning]``; ``settings`` replaces that section)."""
        return cls(PlanningContext.from_config(cfg, robot, table, dynamics, settings))

    @property
    def settings(self) -> PlanningConfig:
        return self.context.settings

    def plan(
        self, prediction: BallPrediction, state: RobotState, previous: CatchPlan | None = None
    ) -> CatchPlan:
        """The first feasible plan of the strategies in order, or no catch with the rejections
        of every candidate tried. ``state`` may be any moment of a flight: a plan can be
        recomputed from a refined prediction, starting from the robot's current state.

        With ``previous`` (the plan in force, planning again in flight) its strategy first
        looks near it (`Problem.focus`): a cheap refinement that keeps the plan's shape; only
        if that fails is the whole search run, with the builds that the look near it left
        (``max_builds`` per strategy and call in all)."""
        spent: Counter[str] = Counter()
        if previous is not None and previous.catches:
            own = [s for s in self.strategies if s.name == previous.strategy]
            if own:
                near = self._search(Problem(prediction, state, self.context, previous), own, spent)
                if near.catches:
                    return near
        return self._search(Problem(prediction, state, self.context), self.strategies, spent)

    def _search(
        self, problem: Problem, strategies: list[CatchStrategy[Any]], spent: Counter[str]
    ) -> CatchPlan:
        """The first plan of ``strategies`` in order; ``spent`` counts each one's builds in
        this call (updated) against ``max_builds``."""
        state = problem.state
        rejections: list[Rejection] = []
        builds = 0
        limit = self.settings.max_builds
        for strategy in strategies:
            if spent[strategy.name] >= limit:
                continue
            found = strategy.candidates(problem)
            rejections.extend(found.rejections)
            for candidate in found.items:
                if spent[strategy.name] == limit:
                    rejections.append(
                        Rejection(strategy.name, Limit.WORK_LIMIT, Phase.PLAN, value=float(limit))
                    )
                    break
                result = strategy.build(problem, candidate)
                builds += 1
                spent[strategy.name] += 1
                if isinstance(result, CatchPlan):
                    return dataclasses.replace(result, rejections=tuple(rejections), tried=builds)
                rejections.append(result)
        return no_catch(state.t, tuple(rejections), builds)

    def refine_catch(
        self, prediction: BallPrediction, state: RobotState, plan: CatchPlan
    ) -> CatchPlan | None:
        """The catching contact of ``plan`` planned again after its rebounds, from a prediction
        of the ball's free flight made from fresh measurements (not from the impact model) and
        from the robot's current state; None if no feasible catch is found (keep the old plan).

        Whatever strategy made the plan, after its last rebound the ball is in free flight and
        what remains is its matched catch: searched every ``catch_step`` from ``refine_lead``
        ahead, on the arm's current IK branch, nearest the catch time planned before first."""
        s = self.settings
        ctx = self.context
        times = np.arange(state.t + s.refine_lead, state.t + 1.2, s.catch_step)
        horizon = getattr(prediction, "horizon", None)
        if horizon is not None:
            times = times[times <= prediction.t0 + horizon - 1e-9]
        if not len(times):
            return None
        P, V, A = prediction.state(times)
        falling = falling_fast_enough(s, V)
        if not falling.any():
            return None
        times, P, V, A = times[falling], P[falling], V[falling], A[falling]
        start = JointStart(state.t, *state.start)
        R_now = ctx.robot.fk(state.q)[1]
        options, _ = screen_catches(
            ctx, plan.strategy, start, times, P, V, A, R_now, same_branch=True,
            phase=Phase.TRANSFER,
            clearance=(lambda t, _: prediction.position(t), state.t, 0.0),
            rank_by_score=False,
        )  # fmt: skip
        # nearest the catch time planned before first: a refinement corrects the plan, it does
        # not look for another one (each new search would pick its own best and jump about)
        planned = plan.t_c if plan.t_c is not None else state.t
        found = sorted(
            (o for group in options for o in group), key=lambda o: (abs(o.t - planned), o.load)
        )
        for option in found[: s.branch_tries]:
            built = build_catch(
                ctx, plan.strategy, start, option, [], [], Phase.TRANSFER,
                prediction.position, state.t,
            )  # fmt: skip
            if isinstance(built, BuiltCatch):
                earlier = tuple(c for c in plan.contacts[:-1] if c.t < state.t)
                return dataclasses.replace(
                    plan,
                    t_plan=state.t,
                    contacts=(*earlier, built.contact),
                    t_rest=built.t_rest,
                    joints=built.joints,
                    margin=built.margin,
                    rejections=(),
                    tried=1,
                )
        return None
