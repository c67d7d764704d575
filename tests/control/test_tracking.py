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
