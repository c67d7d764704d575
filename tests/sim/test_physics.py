"""The plant's ball physics: restitution, air drag, rolling."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ballcatch.config import BallConfig, ScenarioConfig
from ballcatch.control.joint_controller import JointController
from ballcatch.control.trajectory import JointTrajectory
from ballcatch.robot import DynamicsModel
from ballcatch.sim.contact import restitution_contact
from ballcatch.sim.drop_test import measure_restitution
from ballcatch.sim.world import World, drag_constant


@pytest.mark.parametrize("surface", ["plate", "floor"])
@pytest.mark.parametrize("impact_speed", [2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0])
def test_restitution_within_3_percent_from_2_to_6_m_per_s(surface, impact_speed):
    cfg = ScenarioConfig()
    target = {"plate": cfg.ball.restitution_plate, "floor": cfg.ball.restitution_floor}[surface]
    result = measure_restitution(cfg, surface, impact_speed)
    assert result.restitution == pytest.approx(target, rel=0.03)
    assert 0.005 < result.contact_time < 0.03


@pytest.mark.parametrize("restitution", [0.6, 0.9])
def test_other_restitutions_are_calibrated_too(restitution):
    cfg = ScenarioConfig(ball=BallConfig(restitution_plate=restitution))
    result = measure_restitution(cfg, "plate", 4.0)
    assert result.restitution == pytest.approx(restitution, rel=0.03)


def test_held_plate_gives_way_a_little():
    # the arm is PD-held, not rigid: the absolute rebound is lower than the relative one
    result = measure_restitution(ScenarioConfig(), "plate", 4.0)
    assert 0.85 * result.restitution < result.apparent < result.restitution


def test_contact_calibration_rejects_bad_input():
    with pytest.raises(ValueError, match="restitution"):
        restitution_contact(1.2, 0.001)
    with pytest.raises(ValueError, match="too short"):
        restitution_contact(0.8, 0.005)


def fly(cfg: ScenarioConfig, p0, v0, duration):
    world = World(cfg, np.random.default_rng(0))
    world.reset(ball_position=p0, ball_velocity=v0)
    positions = []
    for _ in range(round(duration / world.timestep)):
        world.step(np.zeros(6))
        positions.append(world.truth_ball().position)
    return np.array(positions)


def drag_ode(k, g, p0, v0, duration, n):
    def rhs(_, y):
        v = y[3:]
        return np.concatenate([v, -k * np.linalg.norm(v) * v - [0.0, 0.0, g]])

    t = np.arange(1, n + 1) * duration / n
    sol = solve_ivp(rhs, (0, duration), np.concatenate([p0, v0]), t_eval=t, rtol=1e-11, atol=1e-12)
    return sol.y[:3].T


def test_air_drag_matches_an_independent_integration_of_the_drag_ode():
    cfg = ScenarioConfig()
    no_drag = dataclasses.replace(cfg, world=dataclasses.replace(cfg.world, drag=False))
    k = drag_constant(cfg)
    assert k == pytest.approx(0.0215, abs=2e-4)  # DESIGN.md: k ~ 0.022 1/m for a basketball
    # a throw well away from the robot: 8 m/s, 0.9 s of flight
    p0, v0, duration = np.array([2.5, 3.0, 1.5]), np.array([0.0, -6.0, 5.0]), 0.9
    sim_drag, sim_free = fly(cfg, p0, v0, duration), fly(no_drag, p0, v0, duration)
    n = len(sim_drag)
    ode_drag = drag_ode(k, cfg.world.gravity, p0, v0, duration, n)
    ode_free = drag_ode(0.0, cfg.world.gravity, p0, v0, duration, n)
    # the effect of drag is the same in the plant and in the ODE (integrator errors cancel) ...
    effect_sim, effect_ode = sim_drag - sim_free, ode_drag - ode_free
    assert np.abs(effect_ode[-1]).max() > 0.3  # drag matters: tens of centimetres
    np.testing.assert_allclose(effect_sim, effect_ode, atol=2e-3, rtol=0.01)
    # ... and the absolute path is within the 1 ms Euler step's known error (~ g dt t / 2)
    assert np.abs(sim_drag - ode_drag).max() < 0.5 * cfg.world.gravity * 1e-3 * duration + 2e-3
    # without drag the plant flies the plain parabola
    assert np.abs(sim_free - ode_free).max() < 0.5 * cfg.world.gravity * 1e-3 * duration + 1e-4


def roll_on_tilted_plate(hollow: bool, tilt: float):
    """Fit s(t) of a ball released on the plate tilted by ``tilt`` (rad); return acceleration
    along the slope and the median ratio of rim speed to centre speed (1 = pure rolling)."""
    cfg = ScenarioConfig(ball=BallConfig(hollow=hollow))
    world = World(cfg, np.random.default_rng(0))
    robot = world.robot
    q = robot.home.copy()
    q[4] += tilt
    controller = JointController(robot, DynamicsModel(robot), cfg.controller)
    controller.set_trajectory(JointTrajectory.hold(q))
    p, R = robot.fk(q)
    normal = R[:, 2]
    downhill = np.cross(normal, np.cross([0.0, 0.0, -1.0], normal))
    downhill /= np.linalg.norm(downhill)
    start = p - 0.12 * downhill + normal * cfg.ball.radius
    world.reset(q=q, ball_position=start)
    times, s, spin = [], [], []
    for _ in range(400):
        world.step(controller.update(world.sense()).tau)
        ball = world.truth_ball()
        times.append(world.time)
        s.append((ball.position - start) @ downhill)
        spin.append(np.linalg.norm(ball.angular_velocity))
    times, s, spin = np.array(times), np.array(s), np.array(spin)
    window = times > 0.05
    fit = np.polyfit(times[window], s[window], 2)
    speed = np.polyval(np.polyder(fit), times[window])
    return 2 * fit[0], float(np.median(spin[window] * cfg.ball.radius / speed)), cfg


@pytest.mark.parametrize("hollow", [True, False])
@pytest.mark.parametrize("tilt_deg", [10.0, 20.0])
def test_ball_rolls_down_a_tilted_plate_as_a_ball_does(hollow, tilt_deg):
    tilt = np.radians(tilt_deg)
    acceleration, rolling_ratio, cfg = roll_on_tilted_plate(hollow, tilt)
    inertia_factor = 2.0 / 3.0 if hollow else 2.0 / 5.0  # I / (m r^2): thin shell, solid
    resistance = cfg.ball.rolling_friction / cfg.ball.radius * np.cos(tilt)
    expected = cfg.world.gravity * (np.sin(tilt) - resistance) / (1.0 + inertia_factor)
    assert acceleration == pytest.approx(expected, rel=0.03)
    assert rolling_ratio == pytest.approx(1.0, abs=0.01)  # rolls, does not slide
