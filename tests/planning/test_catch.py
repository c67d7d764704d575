"""The catch planner's pieces: path IK, plate and joint trajectories, contact constraints,
the ideal rebound, feasibility checks, and the plan's diagnostics."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.estimation.impact import reflect
from ballcatch.estimation.prediction import ParabolicPrediction
from ballcatch.planning.catch import CatchPlanner, RobotState
from ballcatch.planning.trajectory import PlateTrajectory, SampledJointTrajectory, plate_phase
from ballcatch.robot import DynamicsModel
from ballcatch.robot.kinematics import follow_path, rot_y, rot_z

G = np.array([0.0, 0.0, -9.81])


@pytest.fixture(scope="module")
def planner(robot, lut_table):
    return CatchPlanner(robot, lut_table, DynamicsModel(robot), ball_radius=0.119, restitution=0.8)


def test_follow_path_tracks_a_smooth_path_on_one_branch(robot, rng):
    for _ in range(50):
        q0 = rng.uniform(0.8 * robot.joint_limits[:, 0], 0.8 * robot.joint_limits[:, 1])
        # keep clear of the elbow and wrist singularities (q3, q5 = 0), where a path changes
        # branch: follow_path stays on one branch by design
        q0[[2, 4]] = rng.choice([-1, 1], 2) * rng.uniform(0.6, 1.4, 2)
        step = rng.normal(0, 0.3, 6)
        step[[2, 4]] = rng.uniform(-0.2, 0.2, 2)
        path = q0 + np.linspace(0, 1, 40)[:, None] * step
        P, R = robot.fk(path)
        wrist = P - robot.geometry.d6 * R[:, :, 2]
        if np.hypot(wrist[:, 0], wrist[:, 1]).min() < 0.15:
            continue  # over the base axis: the shoulder singularity, another branch change
        Q, reachable = follow_path(robot.geometry, q0, P, R)
        assert reachable.all()
        np.testing.assert_allclose(Q[0], q0, atol=1e-9)
        P2, R2 = robot.fk(Q)
        np.testing.assert_allclose(P2, P, atol=1e-9)
        np.testing.assert_allclose(R2, R, atol=1e-9)
        assert np.abs(np.diff(Q, axis=0)).max() < 0.5  # continuous, no branch jumps


def test_plate_phase_meets_its_boundary_states():
    R0, R1 = np.eye(3), rot_z(0.4) @ rot_y(0.6)
    start = (np.array([0.5, 0.0, 0.9]), np.array([0.1, 0.0, 0.0]), np.zeros(3))
    end = (np.array([0.6, 0.2, 1.0]), np.array([0.0, -2.0, -1.0]), np.array([0.0, 0.0, -9.81]))
    plate = PlateTrajectory((plate_phase(0.2, 0.7, start, end, R0, R1),))
    P, V, A, R, W = plate.evaluate(np.array([0.2, 0.7, 1.5]))
    for i, state in ((0, start), (1, end)):
        np.testing.assert_allclose((P[i], V[i], A[i]), state, atol=1e-9)
    np.testing.assert_allclose(R[0], R0, atol=1e-12)
    np.testing.assert_allclose(R[1], R1, atol=1e-9)
    np.testing.assert_allclose(W[[0, 1]], 0.0, atol=1e-12)  # rest-to-rest turn
    np.testing.assert_allclose(V[2], 0.0)  # after the end: holds


def test_sampled_joint_trajectory_interpolates_through_its_samples(rng):
    times = np.linspace(0, 0.5, 26)
    q = np.sin(times)[:, None] * rng.normal(size=6)
    qd = np.cos(times)[:, None] * (q[-1] / np.sin(times[-1]))
    qdd = -q.copy()
    traj = SampledJointTrajectory(times, q, qd, qdd)
    for k in (0, 7, 25):
        got = traj.evaluate(float(times[k]))
        np.testing.assert_allclose(got[0], q[k], atol=1e-12)
    mid = traj.evaluate(0.21)
    np.testing.assert_allclose(mid[0], np.sin(0.21) * (q[-1] / np.sin(0.5)), atol=1e-7)
    np.testing.assert_array_equal(traj.evaluate(1.0)[1], 0.0)


def slow_prediction():
    """A ball lobbed gently into the catch region: slow enough to catch directly (2 m/s)."""
    return ParabolicPrediction(0.0, [0.55, 0.5, 1.0], [0.0, -0.8, 1.8], G)


def test_direct_catch_meets_the_contact_constraints_exactly(robot, planner):
    pred = slow_prediction()
    state = RobotState(0.0, robot.ready, np.zeros(6))
    t_c = 0.35
    joints, reason, t_d, _R_c = planner.direct_trajectory(pred, state, t_c)
    assert joints is not None, reason
    p_b, v_b, _a_b = (x[0] for x in pred.state(np.array([t_c])))
    direction = v_b / np.linalg.norm(v_b)
    q, qd, _qdd = joints.evaluate(t_c)
    p, R = robot.fk(q)
    np.testing.assert_allclose(p, p_b + 0.119 * direction, atol=1e-9)  # eq. (6)
    np.testing.assert_allclose(R[:, 2], -direction, atol=1e-9)
    np.testing.assert_allclose((robot.jacobian(q) @ qd)[:3], v_b, atol=1e-9)
    np.testing.assert_allclose((robot.jacobian(q) @ qd)[3:], 0.0, atol=1e-9)
    assert t_d == pytest.approx(t_c + np.linalg.norm(v_b) / 30.0)  # eq. (7)
    q_end, qd_end, _ = joints.evaluate(t_d)
    np.testing.assert_allclose(qd_end, 0.0, atol=1e-9)  # at rest at t_d (eq. 8)
    a_stop = -30.0 * direction
    p_d = p + v_b * (t_d - t_c) + 0.5 * a_stop * (t_d - t_c) ** 2
    np.testing.assert_allclose(robot.fk(q_end)[0], p_d, atol=1e-9)
    # the trajectory starts where the robot is, at rest
    np.testing.assert_allclose(joints.evaluate(0.0)[0], robot.ready, atol=1e-12)
    # continuity across the contact: no jump in q or qd between the two phases
    before, after = joints.evaluate(t_c - 1e-6), joints.evaluate(t_c + 1e-6)
    np.testing.assert_allclose(before[0], after[0], atol=1e-4)
    np.testing.assert_allclose(before[1], after[1], atol=0.05)


def test_ideal_rebound_is_vertical_and_the_second_contact_time_consistent(planner):
    """Simulate A1 and A2 for the plate pose of eq. (10): the ball leaves straight up and is
    where the plan expects it at t_c."""
    pred = ParabolicPrediction(0.0, [0.5, 1.5, 1.7], [0.0, -3.0, 0.5], G)
    t_r = 0.45
    p_r, normal, p_impact, u, t_c = planner.rebound(pred, t_r)
    v_in = pred.velocity(t_r)
    v_out = reflect(v_in, normal, 0.8)
    np.testing.assert_allclose(v_out[:2], 0.0, atol=1e-12)  # straight up
    assert v_out[2] == pytest.approx(u) and u == pytest.approx(0.8 * np.linalg.norm(v_in))
    np.testing.assert_allclose(p_r, p_impact - 0.119 * normal, atol=1e-12)  # eq. (10)
    tau = t_c - t_r
    assert 0 < tau <= 2 * u / 9.81 + 1e-9  # before it is back at the impact height
    ball_at_tc = p_impact + v_out * tau + 0.5 * G * tau**2
    assert ball_at_tc[2] <= p_impact[2] + u**2 / (2 * 9.81) + 1e-9
    assert (v_out + G * tau)[2] < 0  # on its way down


def test_feasibility_check_reports_the_first_violation(robot, planner):
    times = np.linspace(0.0, 0.5, 251)
    q = np.tile(robot.ready, (len(times), 1))
    zero = np.zeros_like(q)
    assert planner.check(SampledJointTrajectory(times, q, zero, zero)) == "feasible"
    beyond = q.copy()
    beyond[120:, 2] = robot.joint_limits[2, 1] + 0.05
    assert planner.check(SampledJointTrajectory(times, beyond, zero, zero)).startswith(
        "joint range: joint3"
    )
    fast = zero.copy()
    fast[50:, 0] = 7.0
    assert planner.check(SampledJointTrajectory(times, q, fast, zero)).startswith(
        "joint speed: joint1"
    )
    heavy = zero.copy()
    heavy[:, 1] = 400.0  # 400 rad/s^2 on the shoulder
    assert planner.check(SampledJointTrajectory(times, q, zero, heavy)).startswith("torque: joint2")


def test_a_ball_out_of_reach_gives_no_catch_with_diagnostics(robot, planner):
    far = ParabolicPrediction(0.0, [3.0, 3.0, 1.5], [0.0, -1.0, 1.0], G)
    plan = planner.plan(far, RobotState(0.0, robot.ready, np.zeros(6)))
    assert plan.strategy == "none" and plan.joints is None and plan.candidates == ()


def test_a_slow_lob_is_planned_as_a_direct_catch(robot, planner):
    plan = planner.plan(slow_prediction(), RobotState(0.0, robot.ready, np.zeros(6)))
    assert plan.strategy == "direct"
    assert plan.candidates[-1].feasible and plan.candidates[-1].reason == "feasible"
    assert all(not c.feasible for c in plan.candidates[:-1])  # tried in order of score
    scores = [c.score for c in plan.candidates]
    assert scores == sorted(scores, reverse=True)
    assert planner.check(plan.joints) == "feasible"
    assert plan.t_plan < plan.t_c < plan.t_d
