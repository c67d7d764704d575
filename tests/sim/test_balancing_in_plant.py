"""Balancing in the plant: the F/T estimate of a resting ball, a ball brought back to the centre
of a held plate by the LQR (and by the old PD law, selectable), and a ball near the rim that only
the LQR's shift of the plate keeps."""

from __future__ import annotations

import numpy as np

from ballcatch.config import ScenarioConfig, config_from_dict, config_to_dict
from ballcatch.control.catcher import Catcher
from ballcatch.control.joint_controller import JointController
from ballcatch.control.trajectory import JointTrajectory
from ballcatch.planning.plan import CatchPlan, Contact, ContactKind
from ballcatch.robot import DynamicsModel
from ballcatch.sim.episode import make_planner
from ballcatch.sim.world import World

OLD_LAW = {"balancing": "pd", "plate_estimator": "lowpass"}


def _ball_on_level_plate(offset, lut_table, velocity=(0.0, 0.0), **catching):
    data = config_to_dict(ScenarioConfig())
    data["catching"].update(catching)
    cfg = config_from_dict(data)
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
    v = R @ np.array([*velocity, 0.0])
    world.reset(q=q, ball_position=p + R @ np.array([*offset, 0.0]) + 0.1195 * R[:, 2])
    world.data.qvel[world._ball_dof : world._ball_dof + 3] = v
    # rolling, not sliding: spin n x v / r_b (a free joint's angular velocity: body frame)
    R_ball = world.data.xmat[world._ball_body].reshape(3, 3)
    spin = R_ball.T @ np.cross(R[:, 2], v) / cfg.ball.radius
    world.data.qvel[world._ball_dof + 3 : world._ball_dof + 6] = spin
    return world, catcher


def _offset(world):
    p, R = world.truth_plate_pose()
    return (R.T @ (world.truth_ball().position - p))[:2]


def _run(world, catcher, seconds):
    """Step the plant; per control period the ball's distance from the centre (m, inf once off
    the plate) and its speed relative to the plate (m/s)."""
    tau, distance, speed, times = np.zeros(6), [], [], []
    for k in range(round(seconds / world.timestep)):
        if k % 2 == 0:
            tau = catcher.control(world.sense()).tau
            ball = world.truth_ball()
            p, R = world.truth_plate_pose()
            above = (R.T @ (ball.position - p))[2]
            distance.append(np.linalg.norm(_offset(world)) if above > 0.0 else np.inf)
            relative = ball.velocity - world.truth_plate_point_velocity(ball.position)
            speed.append(np.linalg.norm(relative))
            times.append(world.time)
        world.step(tau)
    return np.array(times), np.array(distance), np.array(speed)


def _back_within(times, distance, radius=0.01):
    """The time (s) from which the ball stays within ``radius`` of the centre."""
    outside = np.nonzero(distance >= radius)[0]
    return 0.0 if len(outside) == 0 else float(times[outside[-1]])


def test_the_ft_estimate_of_a_resting_ball_matches_its_position(lut_table):
    world, catcher = _ball_on_level_plate(
        (0.05, -0.03), lut_table, balancing="pd", balance_kp=0.0, balance_kd=0.0
    )  # no tilt: the ball stays where it is
    _run(world, catcher, 0.5)
    # the sensor's bias (0.1 N, 5 mN m) and noise are on: within 1.5 mm
    np.testing.assert_allclose(catcher.balancer.position, _offset(world), atol=1.5e-3)


def test_the_lqr_brings_a_ball_8_cm_off_back_within_1_cm_in_1_5_s(lut_table):
    world, catcher = _ball_on_level_plate((0.08, 0.0), lut_table)
    times, distance, speed = _run(world, catcher, 2.5)
    assert _back_within(times, distance) <= 1.5  # measured: 0.75 s
    assert distance[-1] < 0.005
    assert speed[times > 2.0].max() < 0.01  # at rest on the plate


def test_the_old_pd_law_is_still_selectable_and_slower(lut_table):
    world, catcher = _ball_on_level_plate((0.08, 0.0), lut_table, **OLD_LAW)
    times, distance, _ = _run(world, catcher, 2.5)
    assert catcher.balancer.lqr is None
    old = _back_within(times, distance)  # measured: 1.08 s
    assert old < 2.0
    world, catcher = _ball_on_level_plate((0.08, 0.0), lut_table)
    times, distance, _ = _run(world, catcher, 2.5)
    assert _back_within(times, distance) < 0.85 * old


def test_near_the_rim_the_plate_slides_under_the_ball(lut_table):
    """10 cm off and rolling outwards at 0.3 m/s: the PD law loses the ball over the rim; the
    LQR shifts the plate under it and brings it back."""
    world, catcher = _ball_on_level_plate((0.10, 0.0), lut_table, velocity=(0.3, 0.0), **OLD_LAW)
    _, distance, _ = _run(world, catcher, 2.0)
    assert not np.isfinite(distance[-1]) or distance[-1] > 0.17
    world, catcher = _ball_on_level_plate((0.10, 0.0), lut_table, velocity=(0.3, 0.0))
    _, distance, _ = _run(world, catcher, 2.0)
    assert distance[-1] < 0.01
    shifts = [np.linalg.norm(s.shift) for s in catcher.record.balance_log]
    assert max(shifts) > 0.02
