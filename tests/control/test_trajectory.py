"""Joint trajectories and the joint-limit guard."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.config import ScenarioConfig
from ballcatch.control.joint_controller import JointController
from ballcatch.control.trajectory import (
    JointTrajectory,
    TrajectoryLimitError,
    TrajectoryStartError,
    check_joint_limits,
)
from ballcatch.planning.quintic import QuinticSegment
from ballcatch.robot import DynamicsModel


def test_sample_matches_evaluate(robot):
    q1 = robot.home + 0.3
    traj = JointTrajectory.rest_to_rest([robot.home, q1, robot.home], [0.4, 0.5], t0=0.2)
    times, q, qd, qdd = traj.sample(0.01)
    assert times[0] == 0.2 and times[-1] == pytest.approx(1.1)
    for k in (0, 17, 45, len(times) - 1):
        for got, want in zip((q[k], qd[k], qdd[k]), traj.evaluate(times[k]), strict=True):
            np.testing.assert_allclose(got, want, atol=1e-12)
    np.testing.assert_allclose(traj.evaluate(5.0)[0], robot.home, atol=1e-12)


def test_guard_accepts_a_motion_within_limits(robot):
    check_joint_limits(JointTrajectory.rest_to_rest([robot.home, robot.home + 0.5], [0.4]), robot)


def test_guard_refuses_leaving_the_joint_range(robot):
    target = robot.home.copy()
    target[2] = robot.joint_limits[2, 1] + 0.1
    with pytest.raises(TrajectoryLimitError, match=r"joint3.*position") as error:
        check_joint_limits(JointTrajectory.rest_to_rest([robot.home, target], [1.0]), robot)
    assert error.value.joint == "joint3" and error.value.limit == robot.joint_limits[2, 1]
    assert 0.0 < error.value.t < 1.0


def test_guard_refuses_exceeding_the_speed_limit(robot):
    target = robot.home.copy()
    target[0] += 2.0  # 2 rad in 0.4 s: peak 9.4 rad/s > 6.2 rad/s
    with pytest.raises(TrajectoryLimitError, match=r"joint1.*velocity") as error:
        check_joint_limits(JointTrajectory.rest_to_rest([robot.home, target], [0.4]), robot)
    assert error.value.value > robot.velocity_limits[0]


def test_controller_refuses_before_anything_moves(robot):
    controller = JointController(robot, DynamicsModel(robot), ScenarioConfig().controller)
    before = controller.trajectory
    target = robot.home.copy()
    target[4] = -2.5
    with pytest.raises(TrajectoryLimitError, match="joint5"):
        controller.set_trajectory(JointTrajectory.rest_to_rest([robot.home, target], [1.0]))
    assert controller.trajectory is before


def test_bad_trajectories_are_refused(robot):
    with pytest.raises(ValueError, match="segments"):
        JointTrajectory(())
    with pytest.raises(ValueError, match="waypoints"):
        JointTrajectory.rest_to_rest([robot.home], [0.4])


def test_trajectory_holds_at_rest_before_its_start_and_after_its_end(robot):
    target = robot.home + 0.4
    traj = JointTrajectory.rest_to_rest([robot.home, target], [0.4], t0=1.0)
    for t, q in ((0.0, robot.home), (5.0, target)):
        q_d, qd_d, qdd_d = traj.evaluate(t)
        np.testing.assert_allclose(q_d, q, atol=1e-12)
        np.testing.assert_array_equal(qd_d, 0.0)
        np.testing.assert_array_equal(qdd_d, 0.0)


def test_guard_refuses_a_trajectory_that_does_not_end_at_rest(robot):
    zero = np.zeros(6)
    moving = QuinticSegment.between(
        0.0, 0.3, (robot.home, zero, zero), (robot.home + 0.3, zero + 3.0, zero)
    )
    with pytest.raises(TrajectoryStartError, match="end at rest"):
        check_joint_limits(JointTrajectory((moving,)), robot)


def test_segments_must_join_without_jumps(robot):
    zero = np.zeros(6)
    a = QuinticSegment.between(0.0, 0.4, (robot.home, zero, zero), (robot.home, zero, zero))
    b = QuinticSegment.between(0.4, 0.8, (robot.home + 0.5, zero, zero), (robot.home, zero, zero))
    with pytest.raises(ValueError, match="position jumps"):
        JointTrajectory((a, b))


def test_non_finite_trajectories_are_refused(robot):
    bad = robot.home.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        JointTrajectory.rest_to_rest([robot.home, bad], [0.4])


def test_controller_refuses_a_trajectory_that_starts_elsewhere(robot):
    controller = JointController(robot, DynamicsModel(robot), ScenarioConfig().controller)
    traj = JointTrajectory.rest_to_rest([robot.home + 0.2, robot.home], [0.4])
    with pytest.raises(TrajectoryStartError, match=r"starts 0\.2000 rad"):
        controller.set_trajectory(traj, q_now=robot.home)
    controller.set_trajectory(traj, q_now=robot.home + 0.2)
