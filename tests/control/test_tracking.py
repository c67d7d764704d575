"""Computed-torque + PD tracking in the plant, under the default model mismatch."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.config import ScenarioConfig
from ballcatch.control.joint_controller import JointController, PDGains
from ballcatch.robot import DynamicsModel
from ballcatch.sim.tracking import REFERENCE_MOTION, reference_motion, track
from ballcatch.sim.world import World


def run_motion(cfg: ScenarioConfig, seed: int):
    rng = np.random.default_rng(seed)
    world = World(cfg, rng)
    robot = world.robot
    dynamics = DynamicsModel.from_config(robot, cfg, rng)
    controller = JointController(robot, dynamics, cfg.controller)
    return track(world, controller, reference_motion(robot), 0.8)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_quintic_motion_is_tracked_within_a_few_milliradians(seed):
    log = run_motion(ScenarioConfig(), seed)
    assert np.all(log.rms_error() < 3e-3), log.rms_error()
    assert np.all(log.max_error() < 6e-3), log.max_error()
    assert not log.saturated_steps.any()
    np.testing.assert_allclose(log.q[-1], log.q_desired[-1], atol=4e-3)


def test_feedforward_is_what_makes_tracking_good():
    cfg = ScenarioConfig()
    without = ScenarioConfig(controller=type(cfg.controller)(feedforward=False))
    assert run_motion(without, 0).max_error().max() > 5 * run_motion(cfg, 0).max_error().max()


def test_same_seed_same_motion():
    a, b = run_motion(ScenarioConfig(), 4), run_motion(ScenarioConfig(), 4)
    np.testing.assert_array_equal(a.q, b.q)


def test_reference_motion_is_about_one_radian_on_every_joint_in_0_4_s(robot):
    trajectory = reference_motion(robot)
    assert trajectory.t_end - trajectory.t_start == 0.4
    assert np.all(np.abs(REFERENCE_MOTION) >= 0.8)


def test_gains_from_bandwidth():
    gains = PDGains.from_bandwidth(np.array([2.0, 0.5]), 10.0, 0.7)
    np.testing.assert_allclose(gains.kp, [200.0, 50.0])
    np.testing.assert_allclose(gains.kd, [28.0, 7.0])


def test_the_compiled_control_law_is_the_numpy_one_bit_for_bit(robot):
    """`JointController.torque` (`kernels.computed_torque` around the model's inverse
    dynamics) gives `torque_reference`'s torques, saturation flags and counts to the bit, NaN,
    signed zeros and saturated joints included."""
    from ballcatch.sensors import RobotSensors

    cfg = ScenarioConfig()
    dynamics = DynamicsModel.from_config(robot, cfg, np.random.default_rng(3))
    compiled = JointController(robot, dynamics, cfg.controller)
    reference = JointController(robot, dynamics, cfg.controller)
    assert compiled._compiled is not None
    rng = np.random.default_rng(7)
    low, high = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    for k in range(2000):
        q_d = rng.uniform(low, high)
        qd_d = rng.normal(size=6) * rng.choice([0.001, 0.1, 2.0])
        qdd_d = rng.normal(size=6) * rng.choice([0.1, 10.0, 300.0])
        q = q_d + rng.normal(size=6) * rng.choice([1e-4, 0.05, 1.0])
        qd = qd_d + rng.normal(size=6) * 0.1
        for v in (q_d, qd_d, q, qd):
            if k % 7 == 0:
                v[rng.integers(6)] = rng.choice([0.0, -0.0, np.nan])
        reading = np.concatenate([q, qd])
        s = RobotSensors(t=0.0, q=reading[:6], qd=reading[6:], force=np.zeros(3),
                         torque=np.zeros(3))  # fmt: skip
        got = compiled.torque(s, q_d, qd_d, qdd_d)
        want = reference.torque_reference(s, q_d, qd_d, qdd_d)
        for a, b in ((got.tau, want.tau), (got.demanded, want.demanded)):
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
        assert got.saturated.tolist() == want.saturated.tolist()
    assert compiled.saturation_count.tolist() == reference.saturation_count.tolist()
    assert compiled.saturation_count.sum() > 0
