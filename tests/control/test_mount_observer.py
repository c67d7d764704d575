"""The compliant mount seen from the controller side: its deflection observed from the F/T
sensor against the plant's hidden joint, and the balancing loop that keeps a ball on the sprung
plate (with the observer and the wrench filter, and not without them)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ballcatch.control.mount_observer import MountObserver, WrenchFilter
from ballcatch.robot.mount import MountParameters
from ballcatch.sim.balance_trial import back_within, ball_on_held_plate, run_trial
from ballcatch.sim.tracking import control_decimation

COMPLIANT = {"end_effector": "compliant"}


def test_the_observer_solves_the_mount_law_exactly_for_a_known_motion():
    mount = MountParameters(stiffness=800.0, damping=40.0, travel=0.06, moving_mass=0.6)
    observer = MountObserver(mount, 9.81, cutoff_hz=1000.0)
    l0 = observer.free_length
    dt = 1e-4
    for i in range(4000):  # d = 5 mm sin(20 t): F = k (l0 - d) - c d'
        t = (i + 1) * dt
        d, rate = 0.005 * math.sin(20 * t), 0.1 * math.cos(20 * t)
        observer.update(dt, mount.stiffness * (l0 - d) - mount.damping * rate)
    assert observer.deflection == pytest.approx(0.005 * math.sin(20 * 0.4), abs=2e-5)
    assert observer.rate == pytest.approx(0.1 * math.cos(20 * 0.4), abs=2e-3)
    assert observer.acceleration == pytest.approx(-2.0 * math.sin(20 * 0.4), abs=0.1)
    with pytest.raises(ValueError, match="cutoff_hz"):
        MountObserver(mount, 9.81, cutoff_hz=0.0)


def test_the_wrench_filter_passes_the_mean_and_stops_the_ringing():
    f = WrenchFilter(10.0)
    dt, force, moment = 1e-3, np.zeros(3), np.zeros(3)
    for i in range(2000):
        swing = 8.0 * math.sin(2 * math.pi * 50.0 * i * dt)
        force, moment = f.update(dt, np.array([0.0, 0.0, -6.0 + swing]),
                                 np.array([0.0, 0.48 - 0.08 * swing, 0.0]))  # fmt: skip
    assert force[2] == pytest.approx(-6.0, abs=0.4)
    assert moment[1] == pytest.approx(0.48, abs=0.04)


def test_the_observer_follows_the_plants_hidden_joint_through_a_ball_landing():
    world, catcher = ball_on_held_plate([0.03, 0.0], robot_section=COMPLIANT)
    decimation = control_decimation(world, catcher.controller)
    tau, errors, travel = np.zeros(6), [], 0.0
    for step in range(int(0.8 / world.timestep)):
        if step % decimation == 0:
            tau = catcher.control(world.sense()).tau
            true = world.truth_mount_deflection()[0]
            errors.append(abs(catcher.balancer.mount.deflection - true))
            travel = max(travel, -true)
        world.step(tau)
    assert travel > 0.005  # the ball's weight pushed it in
    # the sensor's bias (0.1 N by default) over k, and its noise
    assert max(errors[50:]) < 0.15 / world.cfg.robot.mount_stiffness + 2e-4


@pytest.mark.parametrize("offset", [[0.08, 0.0], [0.0, -0.08]])
def test_the_balancing_loop_brings_a_ball_back_on_the_sprung_plate(offset):
    world, catcher = ball_on_held_plate(offset, robot_section=COMPLIANT)
    log = run_trial(world, catcher, 3.0)
    assert np.isfinite(log.distance[-1]) and log.distance[-1] < 0.005
    assert back_within(log, 0.01) < 1.2  # measured 0.47-0.70 s (rigid plate: 0.65-0.67 s)


def test_without_the_wrench_filter_the_sprung_plate_loses_the_ball():
    """The ball and the light plate ring against each other at 40-60 Hz: the contact point
    from the raw wrench is wrong by centimetres and the loop drops the ball."""
    world, catcher = ball_on_held_plate([0.08, 0.0], robot_section=COMPLIANT)
    catcher.balancer.wrench_filter = None
    log = run_trial(world, catcher, 3.0)
    assert not (np.isfinite(log.distance[-1]) and log.distance[-1] < 0.01)
