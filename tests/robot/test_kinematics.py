"""Analytic kinematics against MuJoCo's kinematics of the same model file."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ballcatch.robot import TOOL_SITE
from ballcatch.robot.kinematics import rot_y, rot_z


@pytest.fixture(scope="module", params=["rx90b", "tx90"])
def robot(request):
    """Both arms: the TX90 runs the offset paths of the closed form (a1, lateral != 0)."""
    from ballcatch.robot import load_robot

    return load_robot(request.param)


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


def test_fk_memo_answers_a_repeated_joint_vector_with_a_copy_of_the_same_pose(robot, rng):
    from ballcatch.robot.kinematics import forward_kinematics_reference

    q_a, q_b, q_c = random_q(robot, rng, 3)
    p_a, R_a = robot.fk(q_a)
    robot.fk(q_b)  # two remembered: q_a is still answered from the memo
    again = robot.fk(q_a.copy())
    np.testing.assert_array_equal(again[0], p_a)
    np.testing.assert_array_equal(again[1], R_a)
    again[0][:] = np.nan  # a caller may change what it gets, not what the memo keeps
    p_a[:] = np.nan
    np.testing.assert_array_equal(robot.fk(q_a)[0], robot.fk(q_a[None])[0][0])
    robot.fk(q_c)
    robot.fk(q_b)
    q_a[0] += 1e-12  # not bit-equal: computed afresh
    p, R = robot.fk(q_a)
    ref_p, ref_R = forward_kinematics_reference(robot.geometry, q_a)
    np.testing.assert_allclose(p, ref_p, atol=1e-12)
    np.testing.assert_allclose(R, ref_R, atol=1e-12)
    neg = np.array([-0.0, 0.3, 0.2, 0.1, 0.4, 0.5])
    robot.fk(np.abs(neg))
    assert np.signbit(robot.fk(neg)[0]).tolist() == np.signbit(robot.fk(neg[None])[0][0]).tolist()
    np.testing.assert_array_equal(robot.fk(q_a.tolist())[0], p)  # a list: no memo, same pose


def test_fk_memo_keeps_the_rows_of_a_small_batch_which_are_the_single_poses_to_the_bit(robot, rng):
    from ballcatch.robot import kinematics
    from ballcatch.robot.solver import PoseMemo

    for Q in random_q(robot, rng, 200).reshape(100, 2, 6):
        P, R = robot.fk(Q)
        for i in range(2):  # what the memo relies on: a batch's row computed as one vector
            p, r = kinematics.forward_kinematics(robot.geometry, Q[i].copy())
            assert p.tobytes() == P[i].tobytes() and r.tobytes() == R[i].tobytes()
            assert robot.kinematics._poses.lookup(PoseMemo.key(Q[i].copy())) is not None
        P[:] = np.nan  # the caller's batch, not the memo's rows
        assert robot.fk(Q[1].copy())[0].tobytes() == p.tobytes()
    memo = PoseMemo(size=2)
    Q = random_q(robot, rng, 3)
    memo.remember_rows(Q, *robot.fk(Q))  # larger than the memo: not kept
    assert all(memo.lookup(PoseMemo.key(q)) is None for q in Q)


def test_a_copied_or_pickled_pose_memo_starts_empty(robot, rng):
    import copy
    import pickle

    from ballcatch.robot.solver import PoseMemo

    memo = PoseMemo(size=2)
    q = random_q(robot, rng, 1)[0]
    key = PoseMemo.key(q)
    memo.remember(key, *robot.fk(q))
    assert memo.lookup(key) is not None
    assert copy.deepcopy(memo).lookup(key) is None
    restored = pickle.loads(pickle.dumps(memo))
    assert restored.size == 2 and restored.lookup(key) is None
    assert PoseMemo.key(q[None]) is None and PoseMemo.key(q.astype(np.float32)) is None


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


def kernels_agree_with_the_reference(g, Q):
    """FK, Jacobian and IK branches of the compiled kernels against the numpy reference for
    joint vectors Q (N, 6); returns the poses and the branches (Q (N, 8, 6), reachable)."""
    from ballcatch.robot import kinematics as K

    P, R = K.forward_kinematics(g, Q)
    P_ref, R_ref = K.forward_kinematics_reference(g, Q)
    np.testing.assert_allclose(P, P_ref, atol=1e-12)
    np.testing.assert_allclose(R, R_ref, atol=1e-12)
    np.testing.assert_allclose(K.geometric_jacobian(g, Q), K.geometric_jacobian_reference(g, Q),
                               atol=1e-12)  # fmt: skip
    branches, reachable = K.ik_branches(g, P, R)
    reference, reachable_ref = K.ik_branches_reference(g, P, R)
    np.testing.assert_array_equal(reachable, reachable_ref)
    assert np.abs(K.wrap_angle(branches - reference))[reachable].max() < 1e-9
    return P, R, branches, reachable


def test_the_compiled_kernels_agree_with_the_numpy_reference(robot, rng):
    from ballcatch.robot import kinematics as K

    g = robot.geometry
    Q = rng.uniform(-3.5, 3.5, (2000, 6))
    kernels_agree_with_the_reference(g, Q)
    # batch shapes are kept, single vectors too
    assert K.forward_kinematics(g, Q.reshape(40, 50, 6))[1].shape == (40, 50, 3, 3)
    assert K.geometric_jacobian(g, Q[0]).shape == (6, 6)


def test_batched_ik_finds_every_analytic_solution_and_the_branch_it_is_asked_for(robot, rng):
    from ballcatch.robot.kinematics import BRANCHES, arm_branch, wrap_angle

    Q = random_q(robot, rng, 400)
    P, R = robot.fk(Q)
    batch, valid = robot.ik_batch(P, R, reference=Q)
    for k, q in enumerate(Q):
        found = robot.fk(batch[k][valid[k]])[0]
        np.testing.assert_allclose(found, np.broadcast_to(P[k], found.shape), atol=1e-9)
        # the configuration that made the pose is among the batch's (twins nearest it)
        assert np.abs(batch[k][valid[k]] - q).max(axis=1).min() < 1e-7
        for solution in robot.ik(P[k], R[k]):  # every analytic one, up to 2 pi twins
            close = np.abs(wrap_angle(batch[k] - solution)).max(axis=1) < 1e-7
            assert (close & valid[k]).any()
    branch = robot.branch_of(Q)
    expected = [int(np.argmax(np.all(BRANCHES == np.array(arm_branch(robot.geometry, q), float),
                                      axis=1))) for q in Q]  # fmt: skip
    np.testing.assert_array_equal(branch, expected)
    one, ok = robot.ik_on_branch(P, R, branch, Q)
    assert ok.all()
    np.testing.assert_allclose(one, Q, atol=1e-7)


def test_the_batched_6x6_solve_agrees_with_numpy_and_flags_singular_systems(rng):
    from ballcatch import kernels

    A = rng.normal(size=(300, 6, 6))
    b = rng.normal(size=(300, 6))
    A[7] = 0.0
    A[9, 3] = A[9, 2]  # two equal rows
    x, singular = kernels.solve6(A, b)
    assert singular[7] and singular[9] and singular.sum() == 2
    good = ~singular
    np.testing.assert_allclose(x[good], np.linalg.solve(A[good], b[good][..., None])[..., 0],
                               rtol=1e-9, atol=1e-9)  # fmt: skip
    assert np.isinf(x[7]).all()


@pytest.mark.parametrize("a1, lateral", [(-0.05, -0.08), (0.1, -0.2), (0.03, 0.12)])
def test_the_closed_form_holds_for_other_offsets(a1, lateral, rng):
    """Offsets of either sign: kernels against the numpy reference, every reachable branch
    back to its pose, each branch labelled as asked, and nothing inside the lateral cylinder."""
    from ballcatch import kernels
    from ballcatch.robot import kinematics as K

    g = K.ArmGeometry(d1=0.4, a2=0.45, d4=0.4, d6=0.12, a1=a1, lateral=lateral)
    Q = rng.uniform(-3.0, 3.0, (1000, 6))
    P, R, branches, reachable = kernels_agree_with_the_reference(g, Q)
    assert reachable.sum(axis=1).min() >= 1
    flat = branches[reachable]
    P2, R2 = K.forward_kinematics(g, flat)
    np.testing.assert_allclose(P2, np.repeat(P, reachable.sum(axis=1), axis=0), atol=1e-9)
    np.testing.assert_allclose(R2, np.repeat(R, reachable.sum(axis=1), axis=0), atol=1e-9)
    labels = kernels.branch_of(g.vector, kernels.dense(flat))
    np.testing.assert_array_equal(labels, np.nonzero(reachable)[1])
    # a wrist centre closer to the joint-1 axis than the lateral offset cannot be reached
    inside = np.array([[0.5 * abs(lateral), 0.0, 0.9]]) + g.d6 * np.array([[0.0, 0.0, 1.0]])
    assert not K.ik_branches(g, inside, np.eye(3)[None])[1].any()
    assert K.inverse_kinematics(g, inside[0], np.eye(3), np.array([[-4.0, 4.0]] * 6)) == []
