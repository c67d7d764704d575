"""The planner around the strategies: the work limit, planning again near the plan in force,
the catch re-planned after a rebound, and the oracle's thorough search and its replay."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.config import ScenarioConfig, replace, scenario_for
from ballcatch.evaluation.oracle import judge_throw, oracle_settings, start_time, true_flight
from ballcatch.planning.plan import ContactKind, Limit, Phase, Rejection, RobotState
from ballcatch.planning.planner import CatchPlanner
from ballcatch.robot import DynamicsModel
from ballcatch.sim.distributions import PAPER
from ballcatch.sim.throws import Throw


def planner_with(robot, table, **planning):
    cfg = scenario_for(robot.name)
    cfg = replace(cfg, planning=replace(cfg.planning, **planning))
    return CatchPlanner.from_config(cfg, robot, table, DynamicsModel(robot))


def paper_flight(index=0):
    cfg = ScenarioConfig()
    throw = PAPER.sample(index + 1, seed=3)[index]
    flight = true_flight(cfg, throw)
    return throw, flight, start_time(cfg, flight)


def test_a_paper_throw_is_planned_as_a_moving_first_contact_and_a_catch(robot, lut_table):
    planner = planner_with(robot, lut_table)
    _, flight, t0 = paper_flight()
    plan = planner.plan(flight, RobotState(t0, robot.ready, np.zeros(6)))
    assert plan.strategy == "moving"
    rebound, catch = plan.contacts
    # the plate met the 4-5 m/s ball at under half its speed; the ball was caught much slower
    assert np.linalg.norm(rebound.v_plate) < 0.5 * np.linalg.norm(rebound.v_ball)
    assert np.linalg.norm(catch.v_ball) < 0.6 * np.linalg.norm(rebound.v_ball)
    assert rebound.t < rebound.t_out < catch.t < plan.t_rest


def test_plans_keep_the_range_margin_from_the_catch_on(robot, lut_table):
    """`range_margin`: from the catching contact to rest every joint of every plan keeps it
    from both ends of its range (without it, 16 of 100 `paper` first plans of the RX90B end
    within 5 deg, the default toss's once 0.04 deg below joint 5's stop:
    `benchmarks/range_margin.py`; the checks themselves: tests/planning/test_range_margin.py)."""
    cfg = scenario_for(robot.name)
    margin = cfg.planning.range_margin
    planner = planner_with(robot, lut_table)
    closest = []
    for throw in PAPER.sample(8, seed=1):
        flight = true_flight(cfg, throw)
        state = RobotState(start_time(cfg, flight) + 0.01, robot.ready, np.zeros(6))
        plan = planner.plan(flight, state)
        if plan.catches:
            closest.append(plan.range_clearance(robot.joint_limits))
    assert len(closest) >= 6
    assert min(closest) >= margin - 1e-9


def test_the_work_limit_bounds_the_builds_of_each_strategy(robot, lut_table):
    planner = planner_with(robot, lut_table, max_builds=1, strategies=("direct",))
    far = paper_flight()[1]  # too fast to match directly: every direct build fails
    plan = planner.plan(far, RobotState(0.1, robot.ready, np.zeros(6)))
    assert plan.strategy == "none" and plan.tried <= 1
    limits = [r.limit for r in plan.rejections]
    if plan.tried == 1:  # a candidate passed the screens: the others were not built
        assert Limit.WORK_LIMIT in limits


class FailingBuilds:
    """A strategy whose candidates are real and whose every build fails (counted)."""

    def __init__(self, strategy):
        self.strategy, self.name, self.builds = strategy, strategy.name, 0

    def candidates(self, problem):
        return self.strategy.candidates(problem)

    def build(self, problem, candidate):
        self.builds += 1
        return Rejection(self.name, Limit.TORQUE, Phase.APPROACH, t=candidate.t)


def test_a_re_plan_that_fails_near_the_plan_in_force_has_only_the_builds_left(robot, lut_table):
    planner = planner_with(robot, lut_table, max_builds=2)
    _, flight, t0 = paper_flight(1)
    first = planner.plan(flight, RobotState(t0, robot.ready, np.zeros(6)))
    assert first.catches
    t = t0 + 0.1
    q, qd, qdd = first.joints.evaluate(t)
    counted = [FailingBuilds(s) for s in planner.strategies]
    planner.strategies = tuple(counted)
    again = planner.plan(flight, RobotState(t, q, qd, qdd), previous=first)
    assert again.strategy == "none"
    own = next(c for c in counted if c.name == first.strategy)
    assert own.builds == 2  # the look near the plan in force used them all; the whole search
    # then built nothing more of that strategy (the other strategies kept their own limit)
    assert all(c.builds <= 2 for c in counted)


def test_planning_again_in_flight_stays_near_the_plan_in_force(robot, lut_table):
    planner = planner_with(robot, lut_table)
    _, flight, t0 = paper_flight(1)
    first = planner.plan(flight, RobotState(t0, robot.ready, np.zeros(6)))
    assert first.catches
    t = t0 + 0.1
    q, qd, qdd = first.joints.evaluate(t)
    p, v, _ = flight.state(t)
    off_p, off_v = np.array([0.0, 0.01, -0.01]), np.array([0.0, 0.02, 0.0])
    refined = flight.restarted(t, p + off_p, v + off_v, horizon=2.0)
    again = planner.plan(refined, RobotState(t, q, qd, qdd), previous=first)
    assert again.strategy == first.strategy and again.t_plan == t
    assert abs(again.first.t - first.first.t) <= planner.settings.replan_window + 1e-9
    np.testing.assert_allclose(again.joints.evaluate(t + 1e-9)[0], q, atol=1e-6)


def test_the_catch_re_planned_after_a_rebound_keeps_the_rebound_and_corrects_the_catch(
    robot, lut_table
):
    planner = planner_with(robot, lut_table)
    _, flight, t0 = paper_flight(2)
    plan = planner.plan(flight, RobotState(t0, robot.ready, np.zeros(6)))
    rebound = plan.first
    assert rebound.kind is ContactKind.REBOUND
    t = rebound.t_out + 0.08
    q, qd, qdd = plan.joints.evaluate(t)
    # the ball left 5 cm/s slower upwards than planned
    slower = rebound.v_out - np.array([0.0, 0.0, 0.05])
    measured = flight.restarted(rebound.t_out, rebound.p_out, slower)
    fixed = planner.refine_catch(measured, RobotState(t, q, qd, qdd), plan)
    assert fixed is not None and fixed.strategy == plan.strategy
    assert fixed.contacts[0] == rebound and fixed.catch.kind is ContactKind.CATCH
    assert abs(fixed.t_c - plan.t_c) < 0.05  # near the catch planned before
    q_c = fixed.joints.evaluate(fixed.t_c)[0]
    p_ball = measured.position(fixed.t_c)
    np.testing.assert_allclose(robot.fk(q_c)[0] + 0.119 * fixed.catch.normal, p_ball, atol=1e-6)
    np.testing.assert_allclose(fixed.joints.evaluate(t + 1e-9)[0], q, atol=1e-6)


def test_the_oracle_searches_more_and_its_plan_is_caught_in_the_plant(robot, lut_table):
    cfg = scenario_for(robot.name)
    dense = oracle_settings(cfg.planning)
    assert set(dense.strategies) >= {"direct", "moving", "indirect"}
    assert dense.max_builds > cfg.planning.max_builds and dense.candidate_step < 0.005
    # its plans replayed in the plant are caught: which plan the oracle picks hangs on the
    # last bits (near-ties of its ranking), so two throws, one of them at least (both caught,
    # for both arms, as drawn and moved by 1e-9 m)
    caught = 0
    for throw in PAPER.sample(2, seed=4):
        verdict, replay = judge_throw(cfg, throw, robot, lut_table, replay=True)
        assert verdict.catchable and verdict.reason == "" and 0.0 <= verdict.margin <= 1.0
        assert verdict.plan.contacts and verdict.t_start == pytest.approx(0.1)
        caught += replay["outcome"] == "caught"
    assert caught >= 1
    # far out of reach: not catchable, with the binding limit named
    far = Throw(np.array([2.5, 2.5, 1.2]), np.array([0.0, -1.0, 3.0]))
    verdict, replay = judge_throw(cfg, far, robot, lut_table, replay=True)
    assert not verdict.catchable and verdict.strategy == "none" and replay is None
    assert verdict.reason and verdict.margin < 0.0


def test_planning_compiles_nothing_after_the_warm_up(robot, lut_table):
    """Every kernel gets writeable C arrays (`kernels.dense`), the signatures `warm_up` loads:
    a read-only input (a broadcast, a frozen field) would make numba load another compiled
    signature in the middle of a plan (tens of milliseconds, once per process)."""
    import numba

    from ballcatch import kernels

    planner = planner_with(robot, lut_table)
    _, flight, t0 = paper_flight()
    plan = planner.plan(flight, RobotState(t0, robot.ready, np.zeros(6)))
    q, qd, qdd = plan.joints.evaluate(plan.first.t + 0.05)
    planner.refine_catch(flight, RobotState(plan.first.t + 0.05, q, qd, qdd), plan)
    dispatchers = [
        f for f in vars(kernels).values() if isinstance(f, numba.core.registry.CPUDispatcher)
    ]
    assert len(dispatchers) >= 8
    for f in dispatchers:
        for signature in f.signatures:
            readonly = [a for a in signature if isinstance(a, numba.types.Array) and not a.mutable]
            assert not readonly, f"{f.__name__} compiled for read-only input {signature}"


def test_a_strategy_set_brings_its_settings_only_where_the_scenario_left_the_defaults():
    from ballcatch.config import PlanningConfig
    from ballcatch.planning.strategy import SET_SETTINGS, effective_settings

    paper = effective_settings(PlanningConfig(strategy_set="paper"))
    assert paper.budget == SET_SETTINGS["paper"]["budget"] == 0.1
    assert paper.free_turn is False and paper.max_builds == 10
    mine = effective_settings(PlanningConfig(strategy_set="paper", budget=0.05, max_builds=4))
    assert (mine.budget, mine.max_builds) == (0.05, 4)  # the scenario's values stay
    assert mine.free_turn is False  # the set's, where the scenario said nothing
    explicit = PlanningConfig(strategy_set="paper", strategies=("direct", "indirect"))
    assert effective_settings(explicit) == explicit


def test_a_joint_speed_rejection_of_the_screens_names_the_joint(robot, lut_table):
    planner = planner_with(robot, lut_table, strategies=("direct",))
    _, flight, t0 = paper_flight()  # too fast to match directly
    plan = planner.plan(flight, RobotState(t0, robot.ready, np.zeros(6)))
    speed = [r for r in plan.rejections if r.limit is Limit.JOINT_SPEED]
    assert plan.strategy == "none" and speed
    assert all(r.joint in range(1, 7) for r in speed)
    assert any(r.label.startswith("direct joint speed of joint") for r in speed)
