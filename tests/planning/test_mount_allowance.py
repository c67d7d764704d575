"""The planner's model of a compliant mount: the damped-oscillator travel and the mismatch
allowance it gives, and the direct catch that uses it (the plate slower than the ball by up to
the allowance), while the strategies that plan a rebound decline on a compliant plate."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ballcatch.config import ScenarioConfig, replace
from ballcatch.evaluation.envelope import bin_distribution
from ballcatch.evaluation.oracle import start_time, true_flight
from ballcatch.impact import first_peak_factor, mismatch_allowance, mount_travel
from ballcatch.planning.plan import CatchPlan, Limit, RobotState
from ballcatch.planning.planner import CatchPlanner
from ballcatch.planning.strategy import COMPLIANT_STOP_DECELERATION, mount_allowance
from ballcatch.robot import DynamicsModel, load_robot
from ballcatch.robot.mount import with_end_effector


@pytest.mark.parametrize("zeta", [0.0, 0.3, 0.7, 0.999, 1.0, 1.001, 1.5, 3.0])
def test_the_first_peak_of_a_damped_oscillator_matches_its_integration(zeta):
    def rhs(_, y):
        return [y[1], -y[0] - 2.0 * zeta * y[1]]

    solution = solve_ivp(rhs, (0.0, 20.0), [0.0, 1.0], max_step=1e-3, rtol=1e-10, atol=1e-12)
    assert first_peak_factor(zeta) == pytest.approx(solution.y[0].max(), rel=1e-4)


def test_the_allowance_uses_the_budgeted_share_of_the_stroke():
    k, c, stroke, m_p, m_b = 1000.0, 50.0, 0.06, 0.6, 0.62
    allowance = mismatch_allowance(k, c, stroke, m_p, m_b, margin=0.8, stop_deceleration=5.0)
    assert allowance > 1.0
    travel = mount_travel(allowance, k, c, m_p, m_b, stop_deceleration=5.0)
    assert travel == pytest.approx(0.8 * stroke, rel=1e-12)
    # softer, shorter or more heavily loaded mounts absorb less; none at all if the load alone
    # fills the budget
    assert mismatch_allowance(k, c, 0.04, m_p, m_b, stop_deceleration=5.0) < allowance
    assert mismatch_allowance(k, 2 * c, stroke, m_p, m_b, stop_deceleration=5.0) > allowance
    assert mismatch_allowance(100.0, c, 0.04, m_p, m_b, stop_deceleration=5.0) == 0.0


def scenario(end_effector: str, strategy_set: str = "paper") -> ScenarioConfig:
    cfg = ScenarioConfig()
    return replace(
        cfg,
        robot=replace(cfg.robot, end_effector=end_effector),
        planning=replace(cfg.planning, strategy_set=strategy_set),
    )


def plan_for(cfg: ScenarioConfig, table, throw):
    robot = with_end_effector(load_robot(cfg.robot.name), cfg.robot)
    planner = CatchPlanner.from_config(cfg, robot, table, DynamicsModel(robot))
    flight = true_flight(cfg, throw)
    return planner.plan(flight, RobotState(start_time(cfg, flight), robot.ready, np.zeros(6)))


def test_the_rigid_plate_has_no_allowance_and_the_compliant_one_its_model():
    assert mount_allowance(scenario("rigid")) == 0.0
    cfg = scenario("compliant")
    r = cfg.robot
    expected = mismatch_allowance(
        r.mount_stiffness, r.mount_damping, r.mount_travel, r.mount_moving_mass, cfg.ball.mass,
        stop_deceleration=COMPLIANT_STOP_DECELERATION,
    )  # fmt: skip
    assert mount_allowance(cfg) == pytest.approx(expected)


def test_a_fast_throw_the_paper_planner_declines_rigid_it_catches_on_the_compliant_mount(
    lut_table,
):
    """5-5.5 m/s at arrival: the rigid plate must match the ball's velocity (joint speed); the
    compliant one meets it slower by the allowance, with the normal against the ball."""
    throws = bin_distribution(5.0, 5.5).sample(8, seed=7)
    rigid = [plan_for(scenario("rigid"), lut_table, t) for t in throws]
    compliant = [plan_for(scenario("compliant"), lut_table, t) for t in throws]
    # measured: 0 of 8 rigid and 3 of 8 compliant (2-5 of 8 for seeds 7-9; the rest: joint
    # ranges, reach); the nearest rejections are within 0.3 % of a speed limit, so the counts
    # are held with a throw's room
    assert sum(p.strategy != "none" for p in rigid) <= 1
    planned = [p for p in compliant if p.strategy != "none"]
    assert len(planned) >= 2
    allowance = mount_allowance(scenario("compliant"))
    for plan in planned:
        assert isinstance(plan, CatchPlan) and plan.strategy == "direct"
        (contact,) = plan.contacts
        mismatch = contact.v_ball - contact.v_plate
        speed = np.linalg.norm(contact.v_ball)
        assert np.linalg.norm(mismatch) == pytest.approx(min(allowance, speed - 0.75), rel=1e-6)
        # along the normal: no slip at the contact
        n = contact.normal
        assert np.linalg.norm(mismatch - (mismatch @ n) * n) < 1e-6 * speed
        assert mismatch @ n < 0.0


def test_the_rebound_strategies_decline_on_a_compliant_plate(lut_table):
    throw = bin_distribution(4.0, 4.5).sample(1, seed=3)[0]
    plan = plan_for(scenario("compliant", "default"), lut_table, throw)
    moving = [r for r in plan.rejections if r.strategy == "moving"]
    assert [r.limit for r in moving] == [Limit.COMPLIANT]
    assert plan.strategy in ("direct", "none")


def test_the_oracle_judges_a_compliant_plate_with_its_allowance(lut_table):
    """The oracle searches every strategy: on the rigid plate the 5 m/s throw is caught by a
    rebound first; on the compliant one by a direct catch with the mount's mismatch."""
    from ballcatch.evaluation.oracle import judge_throw

    throw = bin_distribution(5.0, 5.5).sample(8, seed=7)[0]
    verdicts = {}
    for end_effector in ("rigid", "compliant"):
        cfg = scenario(end_effector, "default")
        robot = with_end_effector(load_robot("rx90b"), cfg.robot)
        verdicts[end_effector], _ = judge_throw(cfg, throw, robot, lut_table)
    assert verdicts["rigid"].catchable and verdicts["rigid"].strategy == "moving"
    compliant = verdicts["compliant"]
    assert compliant.catchable and compliant.strategy == "direct"
    (contact,) = compliant.plan.contacts
    mismatch = np.linalg.norm(contact.v_ball - contact.v_plate)
    speed = np.linalg.norm(contact.v_ball)
    allowance = mount_allowance(scenario("compliant"))
    assert mismatch == pytest.approx(min(allowance, speed - 0.75), rel=1e-6)
