"""A ball placed on a held, level plate: how fast the balancing brings it back (a bench trial).

`ball_on_held_plate` builds the plant and the controller side as if a direct catch had just
ended at t = 0 with the plate at rest at (0.5, 0, 0.9) m, and puts the ball on the plate at a
given offset and rolling velocity (plate frame). `run_trial` steps it and returns, per control
period, the ball's distance from the plate centre and its speed relative to the plate (truth:
this is the evaluation side), and `back_within` the time from which it stays near the centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ballcatch.config import ScenarioConfig, config_from_dict, config_to_dict
from ballcatch.control.catcher import Catcher
from ballcatch.control.joint_controller import JointController
from ballcatch.control.trajectory import JointTrajectory
from ballcatch.planning.plan import CatchPlan, Contact, ContactKind
from ballcatch.robot import DynamicsModel
from ballcatch.robot.kinematics import Array
from ballcatch.sim.episode import make_planner
from ballcatch.sim.world import World


@dataclass(frozen=True)
class TrialLog:
    """Per control period: time (s), the ball's distance from the plate centre (m; inf once
    it is below the plate's surface plane, i.e. off), its speed relative to the plate (m/s)."""

    t: Array
    distance: Array
    speed: Array


def ball_on_held_plate(
    offset, table=None, velocity=(0.0, 0.0), seed: int = 0, robot_section=None, **catching
) -> tuple[World, Catcher]:
    """The plant and a catcher balancing a ball placed ``offset`` (2,) m from the centre of a
    held plate, rolling at ``velocity`` (2,) m/s (plate axes); ``catching``: overrides of the
    scenario's ``[catching]`` section, ``robot_section`` (a dict) of its ``[robot]`` section
    (e.g. the compliant end effector)."""
    data = config_to_dict(ScenarioConfig())
    data["catching"].update(catching)
    data["robot"].update(robot_section or {})
    cfg = config_from_dict(data)
    world = World(cfg, np.random.default_rng(seed))
    robot = world.robot
    q = robot.ik(np.array([0.5, 0.0, 0.9]), np.eye(3))[0]
    dynamics = DynamicsModel(robot)
    catcher = Catcher(
        cfg, robot, make_planner(cfg, robot, dynamics, table),
        JointController(robot, dynamics, cfg.controller), q,
    )  # fmt: skip
    p, R = robot.fk(q)
    zero = np.zeros(3)
    catch = Contact(ContactKind.CATCH, 0.0, p, R[:, 2], zero, zero)
    catcher.record.plans.append(
        CatchPlan("direct", 0.0, contacts=(catch,), t_rest=0.0, joints=JointTrajectory.hold(q))
    )
    catcher.record.plan_predictions.append(None)  # no flight: the ball starts on the plate
    v = R @ np.array([*velocity, 0.0])
    world.reset(q=q, ball_position=p + R @ np.array([*offset, 0.0]) + 0.1195 * R[:, 2])
    world.data.qvel[world._ball_dof : world._ball_dof + 3] = v
    # rolling, not sliding: spin n x v / r_b (a free joint's angular velocity: body frame)
    R_ball = world.data.xmat[world._ball_body].reshape(3, 3)
    spin = R_ball.T @ np.cross(R[:, 2], v) / cfg.ball.radius
    world.data.qvel[world._ball_dof + 3 : world._ball_dof + 6] = spin
    return world, catcher


def ball_offset(world: World) -> Array:
    """The ball centre's position (2,) m in the plate's x, y axes (truth)."""
    p, R = world.truth_plate_pose()
    return (R.T @ (world.truth_ball().position - p))[:2]


def run_trial(world: World, catcher: Catcher, seconds: float) -> TrialLog:
    """Step the plant for ``seconds`` s with the catcher in the loop."""
    tau, distance, speed, times = np.zeros(world.robot.n_joints), [], [], []
    for k in range(round(seconds / world.timestep)):
        if k % 2 == 0:
            tau = catcher.control(world.sense()).tau
            ball = world.truth_ball()
            p, R = world.truth_plate_pose()
            above = (R.T @ (ball.position - p))[2]
            distance.append(np.linalg.norm(ball_offset(world)) if above > 0.0 else np.inf)
            relative = ball.velocity - world.truth_plate_point_velocity(ball.position)
            speed.append(np.linalg.norm(relative))
            times.append(world.time)
        world.step(tau)
    return TrialLog(np.array(times), np.array(distance), np.array(speed))


def back_within(log: TrialLog, radius: float = 0.01) -> float:
    """The time (s) from which the ball stays within ``radius`` (m) of the centre."""
    outside = np.nonzero(log.distance >= radius)[0]
    return 0.0 if len(outside) == 0 else float(log.t[outside[-1]])
