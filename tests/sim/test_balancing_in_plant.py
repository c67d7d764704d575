"""Balancing in the plant: the F/T estimate of a resting ball, and the ball brought back to the
centre of a held plate."""

from __future__ import annotations

import numpy as np

from ballcatch.config import ScenarioConfig
from ballcatch.control.catcher import Catcher
from ballcatch.control.joint_controller import JointController
from ballcatch.control.trajectory import JointTrajectory
from ballcatch.planning.plan import CatchPlan, Contact, ContactKind
from ballcatch.robot import DynamicsModel
from ballcatch.sim.episode import make_planner
from ballcatch.sim.world import World


def _ball_on_level_plate(offset, lut_table):
    cfg = ScenarioConfig()
    world = World(cfg, np.random.default_rng(0))
    robot = world.robot
    q = robot.ik(np.array([0.5, 0.0, 0.9]), np.eye(3))[0]
    dynamics = DynamicsModel(robot)
    catcher = Catcher(
        cfg, robot, make_planner(cfg, robot, dynamics, lut_table),
        JointController(robot, dynamics, cfg.controller), q,
    )  # fmt: skip
    # pretend a direct catch ended here at t = 0: the balancing controller is on from now
    p, R = robot.fk(q)
    zero = np.zeros(3)
    catch = Contact(ContactKind.CATCH, 0.0, p, R[:, 2], zero, zero)
    held = JointTrajectory.hold(q)
    catcher.record.plans.append(
        CatchPlan(strategy="direct", t_plan=0.0, contacts=(catch,), t_rest=0.0, joints=held)
    )
    world.reset(q=q, ball_position=p + R @ np.array([*offset, 0.0]) + 0.1195 * R[:, 2])
    return world, catcher


def _offset(world):
    p, R = world.truth_plate_pose()
    return (R.T @ (world.truth_ball().position - p))[:2]


def test_the_ft_estimate_of_a_resting_ball_matches_its_position(lut_table):
    world, catcher = _ball_on_level_plate((0.05, -0.03), lut_table)
    catcher.balancer.gains = catcher.balancer.gains.__class__(0.0, 0.0, 0.25, 0.6)  # no tilt
    tau = np.zeros(6)
    for k in range(1000):
        if k % 2 == 0:
            tau = catcher.control(world.sense()).tau
        world.step(tau)
    np.testing.assert_allclose(catcher.balancer.position, _offset(world), atol=1e-3)


def test_balancing_brings_a_ball_8_cm_off_back_to_the_centre(lut_table):
    world, catcher = _ball_on_level_plate((0.08, -0.05), lut_table)
    tau = np.zeros(6)
    speeds = []
    for k in range(12000):  # 6 s
        if k % 2 == 0:
            tau = catcher.control(world.sense()).tau
        world.step(tau)
        if k >= 11000:
            ball = world.truth_ball()
            speeds.append(
                np.linalg.norm(ball.velocity - world.truth_plate_point_velocity(ball.position))
            )
    assert np.linalg.norm(_offset(world)) < 0.01
    assert max(speeds) < 0.02  # at rest on the plate
