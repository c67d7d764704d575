"""Balancing in the plant: the F/T estimate of a resting ball, a ball brought back to the centre
of a held plate by the LQR (and by the old PD law, selectable), and a ball near the rim that only
the LQR's shift of the plate keeps."""

from __future__ import annotations

import numpy as np

from ballcatch.sim.balance_trial import back_within, ball_offset, run_trial
from ballcatch.sim.balance_trial import ball_on_held_plate as _ball_on_level_plate

OLD_LAW = {"balancing": "pd", "plate_estimator": "lowpass"}


def test_the_ft_estimate_of_a_resting_ball_matches_its_position(lut_table):
    world, catcher = _ball_on_level_plate(
        (0.05, -0.03), lut_table, balancing="pd", balance_kp=0.0, balance_kd=0.0
    )  # no tilt: the ball stays where it is
    run_trial(world, catcher, 0.5)
    # the sensor's bias (0.1 N, 5 mN m) and noise are on: within 1.5 mm
    np.testing.assert_allclose(catcher.balancer.position, ball_offset(world), atol=1.5e-3)


def test_the_lqr_brings_a_ball_8_cm_off_back_within_1_cm_in_1_5_s(lut_table):
    world, catcher = _ball_on_level_plate((0.08, 0.0), lut_table)
    log = run_trial(world, catcher, 2.5)
    assert back_within(log) <= 1.5  # measured: 0.65 s
    assert log.distance[-1] < 0.005
    assert log.speed[log.t > 2.0].max() < 0.01  # at rest on the plate


def test_the_old_pd_law_is_still_selectable_and_slower(lut_table):
    world, catcher = _ball_on_level_plate((0.08, 0.0), lut_table, **OLD_LAW)
    log = run_trial(world, catcher, 2.5)
    assert catcher.balancer.lqr is None
    old = back_within(log)  # measured: 1.04 s
    assert old < 2.0
    world, catcher = _ball_on_level_plate((0.08, 0.0), lut_table)
    assert back_within(run_trial(world, catcher, 2.5)) < 0.85 * old


def test_near_the_rim_the_plate_slides_under_the_ball(lut_table):
    """10 cm off and rolling outwards at 0.3 m/s: the PD law loses the ball over the rim; the
    LQR shifts the plate under it and brings it back."""
    world, catcher = _ball_on_level_plate((0.10, 0.0), lut_table, velocity=(0.3, 0.0), **OLD_LAW)
    distance = run_trial(world, catcher, 2.0).distance
    assert not np.isfinite(distance[-1]) or distance[-1] > 0.17
    world, catcher = _ball_on_level_plate((0.10, 0.0), lut_table, velocity=(0.3, 0.0))
    distance = run_trial(world, catcher, 2.0).distance
    assert distance[-1] < 0.01
    shifts = [np.linalg.norm(s.shift) for s in catcher.record.balance_log]
    assert max(shifts) > 0.02
