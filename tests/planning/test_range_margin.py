"""`[planning] range_margin`: from the catching contact on (the stop and the pose at rest) every
joint keeps it from both ends of its range, checked in the full check and in the screens, and
reported as a plan's `range_clearance`."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ballcatch.config import replace, scenario_for
from ballcatch.evaluation.oracle import start_time, true_flight
from ballcatch.planning.plan import (
    CatchPlan,
    Contact,
    ContactKind,
    Limit,
    Phase,
    RobotState,
)
from ballcatch.planning.planner import CatchPlanner
from ballcatch.planning.strategy import PlanningContext
from ballcatch.planning.trajectory import SampledJointTrajectory
from ballcatch.robot import DynamicsModel
from ballcatch.sim.distributions import PAPER


def context(robot, table, **planning) -> PlanningContext:
    cfg = scenario_for(robot.name)
    settings = replace(cfg.planning, **planning)
    return PlanningContext.from_config(cfg, robot, table, DynamicsModel(robot), settings)


def still(q_before, q_after, t_contact=0.5) -> SampledJointTrajectory:
    """At rest at q_before, then (from the contact at t_contact on) at q_after, sampled every
    2 ms (a jump at rest: enough for the range checks, which look at angles only)."""
    times = np.arange(0.0, 1.0 + 1e-9, 0.002)
    q = np.where((times >= t_contact - 1e-9)[:, None], q_after, q_before)
    zero = np.zeros_like(q)
    return SampledJointTrajectory(times, q, zero, zero.copy())


def test_the_full_check_rejects_a_stop_or_rest_within_the_margin(robot, lut_table):
    feas = context(robot, lut_table).feasibility
    margin = feas.settings.range_margin
    assert margin == pytest.approx(np.radians(5.0))
    high = robot.joint_limits[4, 1]
    q = robot.ready.copy()
    near = q.copy()
    near[4] = high - np.radians(1.0)  # inside the margin, inside the range
    phases = [(0.0, Phase.APPROACH), (0.5, Phase.STOP)]
    # before the catch the margin does not apply; from it on it does
    rejection, _ = feas.check_margin(still(near, q), "direct", phases)
    assert rejection is None or rejection.limit is not Limit.RANGE_MARGIN
    rejection, _ = feas.check_margin(still(q, near), "direct", phases)
    assert rejection is not None and rejection.limit is Limit.RANGE_MARGIN
    assert rejection.joint == 5 and rejection.phase is Phase.STOP
    assert rejection.value == pytest.approx(near[4])
    assert rejection.bound == pytest.approx(high - margin)
    # without a margin the same trajectory is not rejected for its range
    bare = context(robot, lut_table, range_margin=0.0).feasibility
    rejection, _ = bare.check_margin(still(q, near), "direct", phases)
    assert rejection is None or rejection.limit not in (Limit.RANGE_MARGIN, Limit.JOINT_RANGE)


def test_the_screens_room_keeps_the_margin_at_the_catch_and_at_rest(robot, lut_table):
    feas = context(robot, lut_table).feasibility
    high = robot.joint_limits[4, 1]
    q = np.tile(robot.ready, (3, 1))
    q[1, 4] = high - np.radians(1.0)  # the catch pose within the margin
    qd = np.zeros((3, 6))
    qd[2, 4] = 0.5  # moving towards the stop: at rest 0.5 * 0.5 rad/s * 0.2 s = 2.9 deg on
    q[2, 4] = high - np.radians(6.0)
    room = feas.catch_room(q, qd, 0.2)
    np.testing.assert_array_equal(room, [True, False, False])
    np.testing.assert_array_equal(feas.stop_room(q, qd, 0.2), [True, True, True])


def test_a_plan_s_range_clearance_counts_from_the_catch_on(robot):
    low, high = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    q = robot.ready.copy()
    approach = q.copy()
    approach[0] = high[0] - 0.001  # close to a stop before the catch: not counted
    q[2] = low[2] + 0.2
    catch = Contact(ContactKind.CATCH, 0.5, np.zeros(3), np.array([0.0, 0.0, 1.0]),
                    np.zeros(3), np.zeros(3))  # fmt: skip
    plan = CatchPlan("direct", 0.0, (catch,), 0.9, still(approach, q))
    clearance = plan.range_clearance(robot.joint_limits)
    assert clearance == pytest.approx(min(0.2, np.min(np.minimum(q - low, high - q))))
    assert CatchPlan("none", 0.0).range_clearance(robot.joint_limits) is None
    # a plan whose samples end before its catch (none after it): its last pose counts
    early = CatchPlan("direct", 0.0, (dataclasses.replace(catch, t=2.0),), 2.5, still(q, q))
    assert early.range_clearance(robot.joint_limits) == pytest.approx(clearance)


def test_the_paper_s_strategy_set_keeps_no_margin():
    from ballcatch.config import PlanningConfig
    from ballcatch.planning.strategy import effective_settings

    assert PlanningConfig().range_margin == pytest.approx(np.radians(5.0))
    assert effective_settings(PlanningConfig(strategy_set="paper")).range_margin == 0.0
    assert effective_settings(PlanningConfig()).range_margin == pytest.approx(np.radians(5.0))


def test_candidates_rejected_for_the_margin_say_so(robot, lut_table):
    """With a margin of 0.45 rad (26 deg) the screens throw out catch poses for it: the
    rejections name the margin at the stop, not the joint range of the transfer."""
    cfg = scenario_for(robot.name)
    strict = CatchPlanner(context(robot, lut_table, range_margin=0.45))
    labels = []
    for throw in PAPER.sample(3, seed=1):
        flight = true_flight(cfg, throw)
        plan = strict.plan(flight, RobotState(start_time(cfg, flight) + 0.01, robot.ready,
                                              np.zeros(6)))  # fmt: skip
        labels += [(r.limit, r.phase) for r in plan.rejections]
        if plan.catches:
            assert plan.range_clearance(robot.joint_limits) >= 0.45 - 1e-9
    assert (Limit.RANGE_MARGIN, Phase.STOP) in labels
