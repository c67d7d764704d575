"""The selection criteria w_j (eq. 4) and w_d (eq. 5)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ballcatch.planning.measures import (
    ManipulabilityModel,
    dynamic_manipulability_raw,
    joint_limit_measure,
)
from ballcatch.robot import TOOL_SITE


@pytest.fixture(scope="module")
def model(robot):
    return ManipulabilityModel(robot)


def test_joint_limit_measure_ramp(robot):
    limits = robot.joint_limits
    middle, half = limits.mean(axis=1), np.diff(limits, axis=1)[:, 0] / 2
    assert joint_limit_measure(middle, limits) == 1.0
    # every joint at 75 % of its half range: still 1; at the limit: 0
    assert joint_limit_measure(middle + 0.75 * half, limits) == pytest.approx(1.0)
    assert joint_limit_measure(middle - half, limits) == 0.0
    assert joint_limit_measure(middle + 1.2 * half, limits) == 0.0
    # one joint on the ramp: the half cosine, continuous at both ends, monotone
    u = np.linspace(0.75, 1.0, 51)
    values = []
    for fraction in u:
        q = middle.copy()
        q[2] = middle[2] + fraction * half[2]
        values.append(joint_limit_measure(q, limits))
    values = np.array(values)
    assert values[0] == pytest.approx(1.0) and values[-1] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.diff(values) <= 1e-12)
    assert values[25] == pytest.approx(0.5)  # half way down the ramp
    # the product over joints
    q = middle.copy()
    q[1] = middle[1] + 0.875 * half[1]
    q[4] = middle[4] - 0.875 * half[4]
    assert joint_limit_measure(q, limits) == pytest.approx(0.25)


def test_wd_matches_a_direct_computation_from_mujoco(robot, model, rng):
    mj_model = mujoco.MjModel.from_xml_path(str(robot.robot_xml))
    data = mujoco.MjData(mj_model)
    for _ in range(20):
        q = rng.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1])
        data.qpos[:] = q
        mujoco.mj_forward(mj_model, data)
        jp, jr = np.zeros((3, 6)), np.zeros((3, 6))
        mujoco.mj_jacSite(mj_model, data, jp, jr, mj_model.site(TOOL_SITE).id)
        M = np.zeros((6, 6))
        mujoco.mj_fullM(mj_model, data, M)
        J = np.vstack([jp, jr])
        direct = np.sqrt(np.linalg.det(J @ np.linalg.inv(M.T @ M) @ J.T))
        assert model.wd_raw(q) == pytest.approx(direct, rel=1e-8)
        assert dynamic_manipulability_raw(J, M) == pytest.approx(direct, rel=1e-8)
        assert model.wd(q) == pytest.approx(direct / model.wd_max, rel=1e-8)


def test_wd_ignores_the_base_and_plate_turns_and_is_normalised(robot, model, rng):
    Q = rng.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1], (300, 6))
    values = np.array([model.wd(q) for q in Q])
    assert values.max() <= 1.0 + 1e-9 and values.min() >= 0.0
    q = Q[0].copy()
    turned = q.copy()
    turned[[0, 5]] += [0.7, -1.3]
    assert model.wd(turned) == pytest.approx(model.wd(q), rel=1e-9)


def test_wd_vanishes_at_singularities(robot, model):
    q = robot.home.copy()
    q[4] = 0.0  # wrist singularity
    assert model.wd(q) < 1e-9
    q = robot.home.copy()
    q[2] = 0.0  # elbow stretched
    assert model.wd(q) < 1e-9
