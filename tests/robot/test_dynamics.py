"""The controller's dynamics model: agrees with MuJoCo, carries a seeded, bounded mismatch."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ballcatch.robot import DynamicsModel


def test_nominal_model_matches_the_model_file(robot, rng):
    model = mujoco.MjModel.from_xml_path(str(robot.robot_xml))
    data = mujoco.MjData(model)
    dynamics = DynamicsModel(robot)
    for _ in range(20):
        q = rng.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1])
        qd, qdd = rng.normal(size=6), rng.normal(size=6)
        data.qpos[:], data.qvel[:] = q, qd
        mujoco.mj_forward(model, data)
        M = np.zeros((6, 6))
        mujoco.mj_fullM(model, data, M)
        B = dynamics.mass_matrix(q)
        np.testing.assert_allclose(B, M, atol=1e-10)
        np.testing.assert_allclose(B, B.T, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(B) > 0)
        bias = data.qfrc_bias + model.dof_damping * qd
        np.testing.assert_allclose(dynamics.bias(q, qd), bias, atol=1e-9)
        np.testing.assert_allclose(dynamics.inverse_dynamics(q, qd, qdd), M @ qdd + bias, atol=1e-9)


def test_gravity_torque_at_home_holds_the_arm(robot):
    g = DynamicsModel(robot).gravity(robot.home)
    # the arm leans forward (+x): the shoulder must pull it back, with tens of N m
    assert -200 < g[1] < -20
    assert g[0] == pytest.approx(0.0, abs=1e-9)


def test_mismatch_is_seeded_and_bounded(robot):
    a = DynamicsModel(robot, np.random.default_rng(7), 0.05, 0.05)
    b = DynamicsModel(robot, np.random.default_rng(7), 0.05, 0.05)
    c = DynamicsModel(robot, np.random.default_rng(8), 0.05, 0.05)
    np.testing.assert_array_equal(a.mismatch.mass_scale, b.mismatch.mass_scale)
    assert not np.array_equal(a.mismatch.mass_scale, c.mismatch.mass_scale)
    for scale in (a.mismatch.mass_scale, a.mismatch.inertia_scale):
        assert np.all(np.abs(scale - 1.0) <= 0.05) and np.any(scale != 1.0)
    assert "plate" in a.mismatch.body_names and "link2" in a.mismatch.body_names
    nominal = DynamicsModel(robot)
    ratio = np.diag(a.mass_matrix(robot.home)) / np.diag(nominal.mass_matrix(robot.home))
    assert np.all(np.abs(ratio - 1.0) < 0.05) and np.any(np.abs(ratio - 1.0) > 1e-4)


def test_bad_mismatch_is_refused(robot):
    with pytest.raises(ValueError, match="mass_mismatch"):
        DynamicsModel(robot, np.random.default_rng(0), mass_mismatch=1.5)
    with pytest.raises(ValueError, match="rng"):
        DynamicsModel(robot, None, mass_mismatch=0.05)


def test_the_controller_model_computes_no_sensors_and_the_same_torques_as_with_them(robot, rng):
    dynamics = DynamicsModel(robot, np.random.default_rng(3), 0.05, 0.05)
    assert dynamics.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_SENSOR
    with_sensors = DynamicsModel(robot, np.random.default_rng(3), 0.05, 0.05)
    with_sensors.model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
    for _ in range(50):
        q, qd, qdd = rng.normal(size=(3, 6))
        got = dynamics.inverse_dynamics(q, qd, qdd)
        assert got.tobytes() == with_sensors.inverse_dynamics(q, qd, qdd).tobytes()
        assert dynamics.mass_matrix(q).tobytes() == with_sensors.mass_matrix(q).tobytes()
