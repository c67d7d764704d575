"""Analytic kinematics against MuJoCo's kinematics of the same model file."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ballcatch.robot import TOOL_SITE
from ballcatch.robot.kinematics import rot_y, rot_z


@pytest.fixture(scope="module")
def mj(robot):
    model = mujoco.MjModel.from_xml_path(str(robot.robot_xml))
    return model, mujoco.MjData(model)


def random_q(robot, rng, n):
    return rng.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1], size=(n, 6))


def mujoco_pose_and_jacobian(mj, q):
    model, data = mj
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    site = data.site(TOOL_SITE)
    jac_pos, jac_rot = np.zeros((3, 6)), np.zeros((3, 6))
    mujoco.mj_jacSite(model, data, jac_pos, jac_rot, site.id)
    return site.xpos.copy(), site.xmat.reshape(3, 3).copy(), np.vstack([jac_pos, jac_rot])


def test_fk_and_jacobian_agree_with_mujoco(robot, mj, rng):
    for q in random_q(robot, rng, 1000):
        p_mj, R_mj, J_mj = mujoco_pose_and_jacobian(mj, q)
        p, R = robot.fk(q)
        np.testing.assert_allclose(p, p_mj, atol=1e-9)
        np.testing.assert_allclose(R, R_mj, atol=1e-9)
        np.testing.assert_allclose(robot.jacobian(q), J_mj, atol=1e-9)


def test_fk_is_vectorised(robot, rng):
    Q = random_q(robot, rng, 50).reshape(5, 10, 6)
    P, R = robot.fk(Q)
    assert P.shape == (5, 10, 3) and R.shape == (5, 10, 3, 3)
    p, r = robot.fk(Q[3, 7])
    np.testing.assert_allclose(P[3, 7], p, atol=1e-15)
    np.testing.assert_allclose(R[3, 7], r, atol=1e-15)
    assert robot.jacobian(Q).shape == (5, 10, 6, 6)


def test_jacobian_matches_finite_differences(robot, rng):
    step = 1e-6
    for q in random_q(robot, rng, 50):
        J = robot.jacobian(q)
        _p, R = robot.fk(q)
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = step
            p_plus, R_plus = robot.fk(q + dq)
            p_minus, R_minus = robot.fk(q - dq)
            np.testing.assert_allclose((p_plus - p_minus) / (2 * step), J[:3, i], atol=1e-7)
            # angular velocity from dR R^T = [w]x
            W = (R_plus - R_minus) / (2 * step) @ R.T
            np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], J[3:, i], atol=1e-7)


def assert_round_trip(robot, q):
    p, R = robot.fk(q)
    solutions = robot.ik(p, R)
    assert solutions, f"no IK solution for a reachable pose (q={q})"
    Q = np.array(solutions)
    assert np.all(robot.within_joint_limits(Q))
    P, Rs = robot.fk(Q)
    np.testing.assert_allclose(P, np.broadcast_to(p, P.shape), atol=1e-9)
    np.testing.assert_allclose(Rs, np.broadcast_to(R, Rs.shape), atol=1e-9)
    return solutions


def test_ik_round_trip_on_thousands_of_random_poses(robot, rng):
    counts = []
    for q in random_q(robot, rng, 3000):
        solutions = assert_round_trip(robot, q)
        counts.append(len(solutions))
        # the configuration the pose came from is one of the solutions
        assert min(np.max(np.abs(s - q)) for s in solutions) < 1e-6
    assert max(counts) > 8  # the 2*pi twins of joints 4 and 6 are enumerated


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6))
def test_ik_round_trip_property(robot, unit):
    # strictly inside the ranges: at a joint limit *and* a stretched elbow the elbow angle is
    # ill-conditioned (~1e-7 rad from acos near 1) and a branch may fall just outside the range
    low, high = robot.joint_limits[:, 0] + 1e-6, robot.joint_limits[:, 1] - 1e-6
    q = low + (np.array(unit) + 1.0) / 2.0 * (high - low)
    assert_round_trip(robot, q)


@pytest.mark.parametrize(
    "q",
    [
        [0.3, 0.2, 1.0, 0.4, 0.0, -0.5],  # wrist singularity: q5 = 0
        [0.3, 0.2, 1.0, 0.4, 3e-10, -0.5],  # just off it: q4 and q6 nearly aligned
        [0.3, 0.2, 1.0, 0.4, -1e-9, 1.2],
        [0.3, 0.2, 1.0, -2.0, 1e-8, 2.5],
        [0.3, 0.2, 1.0, 0.4, 2e-7, -0.5],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # arm stretched up: shoulder and wrist singular
        [0.5, 0.4, 0.0, 0.0, 0.3, 0.0],  # elbow stretched
        [1.0, -0.9, 1.8, 0.0, -0.9, 0.0],  # wrist centre right above the base
    ],
)
def test_ik_singular_poses_do_not_crash_and_round_trip(robot, q):
    assert_round_trip(robot, np.array(q))


def test_ik_unreachable_and_invalid_poses_give_no_solution(robot):
    assert robot.ik(np.array([2.0, 0.0, 0.5]), np.eye(3)) == []
    assert robot.ik(np.array([0.0, 0.0, -1.5]), np.eye(3)) == []
    assert robot.ik(np.array([np.nan, 0.0, 0.5]), np.eye(3)) == []


def test_ik_respects_joint_limits(robot):
    # plate facing straight down right in front of the base needs q5 beyond its range
    # in some branches; every returned solution is inside the limits
    p = np.array([0.6, 0.0, 0.5])
    R = rot_y(np.pi)
    solutions = robot.ik(p, R)
    assert solutions
    assert all(robot.within_joint_limits(s) for s in solutions)


def test_rotations_are_proper(rng):
    angles = rng.uniform(-4, 4, 20)
    for R in (rot_y(angles), rot_z(angles)):
        np.testing.assert_allclose(
            R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14
        )
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
