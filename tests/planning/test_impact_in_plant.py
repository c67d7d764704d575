"""The impact law against the plant: a moving first contact planned by the default planner,
run in the plant open loop with exact ball measurements; where and how the ball leaves the
plate against the plan's prediction (`ballcatch.impact.separation` with the calibrated
``rebound_restitution``)."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.config import scenario_for
from ballcatch.evaluation.oracle import start_time, true_flight
from ballcatch.planning.plan import ContactKind, RobotState
from ballcatch.planning.planner import CatchPlanner
from ballcatch.robot import DynamicsModel
from ballcatch.sim.distributions import PAPER
from ballcatch.sim.episode import LOG_COLUMNS
from ballcatch.sim.replay import replay_plan

COL = {name: i for i, name in enumerate(LOG_COLUMNS)}


@pytest.mark.parametrize("index", [0, 1, 2])
def test_the_ball_leaves_a_moving_plate_as_the_impact_law_predicts(robot, lut_table, index):
    cfg = scenario_for(robot.name)
    planner = CatchPlanner.from_config(cfg, robot, lut_table, DynamicsModel(robot))
    throw = PAPER.sample(3, seed=2)[index]
    flight = true_flight(cfg, throw)
    plan = planner.plan(flight, RobotState(start_time(cfg, flight), robot.ready, np.zeros(6)))
    rebound = plan.first
    assert rebound.kind is ContactKind.REBOUND
    log = replay_plan(cfg, throw, plan, table=lut_table).log
    t, on = log[:, COL["t"]], log[:, COL["ball_on_plate"]] > 0.5
    touch = int(np.argmax(on & (t > rebound.t - 0.03)))
    leave = touch + int(np.argmax(~on[touch:]))
    # the contact begins and ends when planned (the log is every 1 ms)
    assert abs(t[touch] - rebound.t) <= 0.002
    assert abs(t[leave] - rebound.t_out) <= 0.002
    # the ball leaves where and how the plan said: a few mm, a few cm/s
    p_ball, v_ball = log[leave, COL["ball_x"] : COL["ball_z"] + 1], log[leave, 4:7]
    predicted = rebound.p_out + rebound.v_out * (t[leave] - rebound.t_out)
    assert np.linalg.norm(p_ball - predicted) < 0.004
    n = rebound.normal
    error = v_ball - rebound.v_out
    assert abs(error @ n) < 0.1  # along the normal: the apparent restitution
    assert np.linalg.norm(error - (error @ n) * n) < 0.12  # along the plate
