"""The paper's planner (strategy set ``paper``): path IK, plate and joint trajectories, the direct
catch's contact constraints (eq. 6-8), the indirect catch's rebound (eq. 10) and second contact,
feasibility checks, the plan's diagnostics, and planning again from a moving robot."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.config import replace, scenario_for
from ballcatch.estimation.impact import reflect
from ballcatch.estimation.prediction import ParabolicPrediction
from ballcatch.planning.plan import ContactKind, Limit, Phase, RobotState
from ballcatch.planning.planner import CatchPlanner
from ballcatch.planning.strategies.indirect import second_contacts
from ballcatch.planning.trajectory import PlateTrajectory, SampledJointTrajectory, plate_phase
from ballcatch.robot import DynamicsModel
from ballcatch.robot.kinematics import follow_path, rot_y, rot_z

G = np.array([0.0, 0.0, -9.81])


@pytest.fixture(scope="module")
def planner(robot, lut_table):
    cfg = scenario_for(robot.name)
    cfg = replace(cfg, planning=replace(cfg.planning, strategy_set="paper"))
    return CatchPlanner.from_config(cfg, robot, lut_table, DynamicsModel(robot))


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


def test_sampled_joint_trajectory_solves_each_segment_once_and_gives_the_same_bits(rng):
    from ballcatch.planning.quintic import QuinticSegment

    times = np.linspace(0, 0.5, 26)
    q, qd, qdd = (rng.normal(size=(26, 6)) for _ in range(3))
    traj = SampledJointTrajectory(times, q, qd, qdd)
    for t in rng.uniform(0.0, 0.5, 200):
        k = int(np.searchsorted(times, t, side="right")) - 1
        fresh = QuinticSegment.between(
            times[k], times[k + 1], (q[k], qd[k], qdd[k]), (q[k + 1], qd[k + 1], qdd[k + 1])
        ).evaluate(float(t))
        for got, want in zip(traj.evaluate(float(t)), fresh, strict=True):
            np.testing.assert_array_equal(got, want)
    segment = traj._segment(3)
    assert traj._segment(3) is segment and traj._segment(4) is not segment
    first = traj.evaluate(0.123)
    first[0][:] = np.nan  # a caller may change what it gets, not the next answer
    for got, want in zip(traj.evaluate(0.123), traj._segment(6).evaluate(0.123), strict=True):
        np.testing.assert_array_equal(got, want)


def slow_prediction():
    """A ball lobbed gently into the catch region: slow enough to catch directly (2 m/s)."""
    return ParabolicPrediction(0.0, [0.55, 0.5, 1.0], [0.0, -0.8, 1.8], G)


def at_ready(robot, t=0.0):
    return RobotState(t, robot.ready, np.zeros(6))


def test_a_direct_catch_meets_the_contact_constraints_exactly(robot, planner):
    pred = slow_prediction()
    plan = planner.plan(pred, at_ready(robot))
    assert plan.strategy == "direct" and [c.kind for c in plan.contacts] == [ContactKind.CATCH]
    t_c, joints = plan.t_c, plan.joints
    p_b, v_b, _a_b = (x[0] for x in pred.state(np.array([t_c])))
    direction = v_b / np.linalg.norm(v_b)
    q, qd, _qdd = joints.evaluate(t_c)
    p, R = robot.fk(q)
    np.testing.assert_allclose(p, p_b + 0.119 * direction, atol=1e-9)  # eq. (6)
    np.testing.assert_allclose(R[:, 2], -direction, atol=1e-9)
    np.testing.assert_allclose((robot.jacobian(q) @ qd)[:3], v_b, atol=1e-9)
    np.testing.assert_allclose((robot.jacobian(q) @ qd)[3:], 0.0, atol=1e-9)
    catch = plan.catch
    np.testing.assert_allclose(catch.p_plate, p, atol=1e-9)
    np.testing.assert_allclose(catch.v_plate, v_b, atol=1e-12)
    assert plan.t_d == pytest.approx(t_c + np.linalg.norm(v_b) / 30.0)  # eq. (7)
    q_stop, qd_stop, _ = joints.evaluate(plan.t_d)
    # the plate centre at rest at t_d at the eq. (8) point; the plate still turning level
    np.testing.assert_allclose((robot.jacobian(q_stop) @ qd_stop)[:3], 0.0, atol=1e-9)
    a_stop = -30.0 * direction
    p_d = p + v_b * (plan.t_d - t_c) + 0.5 * a_stop * (plan.t_d - t_c) ** 2
    np.testing.assert_allclose(robot.fk(q_stop)[0], p_d, atol=1e-9)
    q_end, qd_end, _ = joints.evaluate(joints.t_end)
    assert joints.t_end == pytest.approx(t_c + planner.settings.level_time)
    np.testing.assert_allclose(qd_end, 0.0, atol=1e-9)  # at rest, level, at the same point
    p_end, R_end = robot.fk(q_end)
    np.testing.assert_allclose(p_end, p_d, atol=1e-9)
    np.testing.assert_allclose(R_end[:, 2], [0.0, 0.0, 1.0], atol=1e-9)
    # the trajectory starts where the robot is, at rest
    np.testing.assert_allclose(joints.evaluate(0.0)[0], robot.ready, atol=1e-12)
    # continuity across the contact: no jump in q or qd between the two phases
    before, after = joints.evaluate(t_c - 1e-6), joints.evaluate(t_c + 1e-6)
    np.testing.assert_allclose(before[0], after[0], atol=1e-4)
    np.testing.assert_allclose(before[1], after[1], atol=0.05)
    assert 0.0 < plan.margin < 1.0


def test_the_ideal_rebound_is_vertical_and_the_second_contacts_consistent(planner):
    """Simulate A1 and A2 for the plate pose of eq. (10): the ball leaves straight up and is
    where the plan expects it at each second contact."""
    from ballcatch.estimation.impact import vertical_rebound_normal

    pred = ParabolicPrediction(0.0, [0.5, 1.5, 1.7], [0.0, -3.0, 0.5], G)
    t_r = 0.45
    v_in = pred.velocity(t_r)
    normal = vertical_rebound_normal(v_in, G)
    v_out = reflect(v_in, normal, 0.8)
    np.testing.assert_allclose(v_out[:2], 0.0, atol=1e-12)  # straight up
    u = 0.8 * np.linalg.norm(v_in)
    assert v_out[2] == pytest.approx(u)
    p_impact = pred.position(t_r)
    contacts = second_contacts(planner.context, p_impact, u, t_r)
    assert len(contacts) > 3
    for t_c, ball, v_ball in contacts:
        tau = t_c - t_r
        np.testing.assert_allclose(ball, p_impact + v_out * tau + 0.5 * G * tau**2, atol=1e-12)
        np.testing.assert_allclose(v_ball, v_out + G * tau, atol=1e-12)
        assert v_ball[2] < 0 and np.allclose(v_ball[:2], 0.0)  # on its way down, vertical
        stop_end = ball[2] - 0.119 - v_ball[2] ** 2 / (2 * 30.0)
        s = planner.settings
        assert stop_end >= s.floor_clearance + s.min_stop_height
    speeds = [-v[2] for _, _, v in contacts]
    assert speeds == sorted(speeds) and speeds[0] == pytest.approx(1.0)


def test_the_feasibility_check_reports_the_first_violation_as_a_value(robot, planner):
    feas = planner.context.feasibility
    times = np.linspace(0.0, 0.5, 251)
    q = np.tile(robot.ready, (len(times), 1))
    zero = np.zeros_like(q)
    phases = [(0.0, Phase.APPROACH), (0.3, Phase.STOP)]
    assert feas.check(SampledJointTrajectory(times, q, zero, zero), "direct", phases) is None
    beyond = q.copy()
    beyond[180:, 2] = robot.joint_limits[2, 1] + 0.05
    r = feas.check(SampledJointTrajectory(times, beyond, zero, zero), "direct", phases)
    assert (r.limit, r.joint, r.phase) == (Limit.JOINT_RANGE, 3, Phase.STOP)
    assert r.t == pytest.approx(times[180]) and r.bound == pytest.approx(robot.joint_limits[2, 1])
    fast = zero.copy()
    fast[50:, 0] = 7.0
    r = feas.check(SampledJointTrajectory(times, q, fast, zero), "direct", phases)
    assert (r.limit, r.joint, r.phase, r.value) == (Limit.JOINT_SPEED, 1, Phase.APPROACH, 7.0)
    heavy = zero.copy()
    heavy[:, 1] = 400.0  # 400 rad/s^2 on the shoulder
    r = feas.check(SampledJointTrajectory(times, q, zero, heavy), "direct", phases)
    assert (r.limit, r.joint) == (Limit.TORQUE, 2) and r.value > 0.9 * robot.torque_limits[1]
    low = q.copy()
    low[:, 1] = 2.0  # shoulder folded forward: the plate near the floor
    r = feas.check(SampledJointTrajectory(times, low, zero, zero), "direct", phases)
    assert r is not None and r.limit in (Limit.FLOOR, Limit.JOINT_RANGE, Limit.BASE)


def test_a_ball_out_of_reach_gives_no_catch_with_diagnostics(robot, planner):
    far = ParabolicPrediction(0.0, [3.0, 3.0, 1.5], [0.0, -1.0, 1.0], G)
    plan = planner.plan(far, at_ready(robot))
    assert plan.strategy == "none" and plan.joints is None and not plan.catches
    assert {r.limit for r in plan.rejections} == {Limit.REGION}
    assert {r.strategy for r in plan.rejections} == {"direct", "indirect"}


def test_a_slow_lob_is_planned_as_a_direct_catch(robot, planner):
    plan = planner.plan(slow_prediction(), at_ready(robot))
    assert plan.strategy == "direct" and plan.tried >= 1
    assert planner.context.feasibility.check(plan.joints, "direct", [(0.0, Phase.APPROACH)]) is None
    assert plan.t_plan < plan.t_c < plan.t_d


def rebound_prediction():
    """A 4 m/s ball descending at 50 degrees: too fast to match directly from the ready pose,
    planned as an indirect catch."""
    return ParabolicPrediction(0.0, [0.5, 1.614, 1.102], [0.0, -2.571, 2.331], G)


def test_an_indirect_catch_rebounds_off_a_resting_plate_and_meets_the_falling_ball(robot, planner):
    pred = rebound_prediction()
    plan = planner.plan(pred, at_ready(robot))
    assert plan.strategy == "indirect", [str(r) for r in plan.rejections]
    rebound, catch = plan.contacts
    assert (rebound.kind, catch.kind) == (ContactKind.REBOUND, ContactKind.CATCH)
    t_r = rebound.t
    assert plan.t_plan < t_r < plan.t_c < plan.t_d
    # eq. (10) at t_r: at rest, normal -s/|s|, centre r_b below the ball along the normal
    q_r, qd_r, qdd_r = plan.joints.evaluate(t_r)
    np.testing.assert_allclose(qd_r, 0.0, atol=1e-9)
    np.testing.assert_allclose(qdd_r, 0.0, atol=1e-9)
    p_b, v_b = pred.position(t_r), pred.velocity(t_r)
    s = v_b / np.linalg.norm(v_b) + G / 9.81
    normal = -s / np.linalg.norm(s)
    p_r, R_r = robot.fk(q_r)
    np.testing.assert_allclose(R_r[:, 2], normal, atol=1e-9)
    np.testing.assert_allclose(p_r, p_b - 0.119 * normal, atol=1e-9)
    np.testing.assert_allclose(rebound.p_plate, p_r, atol=1e-9)
    np.testing.assert_allclose(rebound.v_plate, 0.0)
    # the ideal rebound (A1, A2) and the second contact: level, under the ball, with its velocity
    v_up = reflect(v_b, normal, 0.8)
    np.testing.assert_allclose(rebound.v_out, v_up, atol=1e-9)
    tau = plan.t_c - t_r
    ball_c, v_ball_c = p_b + v_up * tau + 0.5 * G * tau**2, v_up + G * tau
    q_c, qd_c, _ = plan.joints.evaluate(plan.t_c)
    p_c, R_c = robot.fk(q_c)
    np.testing.assert_allclose(R_c[:, 2], [0.0, 0.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(p_c, ball_c - [0.0, 0.0, 0.119], atol=1e-9)
    np.testing.assert_allclose(robot.jacobian(q_c) @ qd_c, np.r_[v_ball_c, 0, 0, 0], atol=1e-9)
    assert v_ball_c[2] < 0
    # at rest at t_d, |v| / 30 later (eq. 7)
    assert plan.t_d == pytest.approx(plan.t_c + np.linalg.norm(v_ball_c) / 30.0)
    np.testing.assert_allclose(plan.joints.evaluate(plan.t_d)[1], 0.0, atol=1e-9)
    # between the contacts the plate stays below the rising and falling ball
    times = np.linspace(t_r + 0.02, plan.t_c - 0.002, 200)
    ball_z = p_b[2] + v_up[2] * (times - t_r) - 4.905 * (times - t_r) ** 2
    plate_z = np.array([robot.fk(plan.joints.evaluate(t)[0])[0][2] for t in times])
    assert np.all(ball_z - 0.119 - plate_z > -1e-3)
    # every phase joins without a jump
    for t in (t_r, plan.t_c):
        before, after = plan.joints.evaluate(t - 1e-6), plan.joints.evaluate(t + 1e-6)
        np.testing.assert_allclose(before[0], after[0], atol=1e-4)
        np.testing.assert_allclose(before[1], after[1], atol=0.05)


def test_a_plan_recomputed_in_flight_starts_from_the_robots_current_state(robot, planner):
    first = planner.plan(slow_prediction(), at_ready(robot))
    t_now = 0.15
    q, qd, _ = first.joints.evaluate(t_now)
    assert np.abs(qd).max() > 0.05  # the robot is moving
    refined = ParabolicPrediction(0.0, [0.55, 0.52, 1.0], [0.0, -0.8, 1.8], G)  # 2 cm off
    second = planner.plan(refined, RobotState(t_now, q, qd))
    assert second.strategy == "direct" and second.t_plan == t_now
    q2, qd2, _ = second.joints.evaluate(t_now + 1e-9)
    np.testing.assert_allclose(q2, q, atol=1e-6)
    np.testing.assert_allclose(qd2, qd, atol=1e-4)
    p_c = robot.fk(second.joints.evaluate(second.t_c)[0])[0]
    p_b, v_b = refined.position(second.t_c), refined.velocity(second.t_c)
    np.testing.assert_allclose(p_c, p_b + 0.119 * v_b / np.linalg.norm(v_b), atol=1e-9)


def test_the_paper_set_fixes_the_papers_settings(robot, lut_table):
    cfg = scenario_for(robot.name)
    default = CatchPlanner.from_config(cfg, robot, lut_table, DynamicsModel(robot))
    paper_cfg = replace(cfg, planning=replace(cfg.planning, strategy_set="paper"))
    paper = CatchPlanner.from_config(paper_cfg, robot, lut_table, DynamicsModel(robot))
    assert [s.name for s in paper.strategies] == ["direct", "indirect"]
    assert [s.name for s in default.strategies] == ["moving", "direct"]
    assert paper.settings.min_stop_time == 0.0 and paper.settings.stop_shapes == ("cartesian",)
    assert default.settings.min_stop_time > 0.0
