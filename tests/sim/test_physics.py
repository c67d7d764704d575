"""The plant's ball physics: restitution, air drag, rolling."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ballcatch.config import BallConfig, ScenarioConfig, replace
from ballcatch.control.joint_controller import JointController
from ballcatch.control.trajectory import JointTrajectory
from ballcatch.robot import DynamicsModel
from ballcatch.sim.contact import restitution_contact
from ballcatch.sim.drop_trial import measure_restitution
from ballcatch.sim.tracking import ControlLoop
from ballcatch.sim.world import World, drag_constant


def restitution_errors(surface: str, speeds) -> np.ndarray:
    cfg = ScenarioConfig()
    target = {"plate": cfg.ball.restitution_plate, "floor": cfg.ball.restitution_floor}[surface]
    results = [measure_restitution(cfg, surface, v) for v in speeds]
    assert all(0.005 < r.contact_time < 0.03 for r in results)
    return np.array([r.restitution for r in results]) / target - 1.0


@pytest.mark.parametrize("surface", ["plate", "floor"])
def test_restitution_within_3_percent_from_2_to_6_m_per_s(surface):
    # 17 speeds; where within a step the impact falls varies with the speed
    errors = restitution_errors(surface, np.linspace(2.0, 6.0, 17))
    assert np.abs(errors).max() < 0.03, errors.round(4)


@pytest.mark.slow
@pytest.mark.parametrize("surface", ["plate", "floor"])
def test_restitution_within_3_percent_dense_scan(surface):
    errors = restitution_errors(surface, np.linspace(2.0, 6.0, 161))
    assert np.abs(errors).max() < 0.03, (errors.min(), errors.max())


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
        restitution_contact(1.2, 0.001, 0.012)
    with pytest.raises(ValueError, match="too short"):
        restitution_contact(0.8, 0.005, 0.012)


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
    no_drag = replace(cfg, world=replace(cfg.world, drag=False))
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


def roll_on_tilted_plate(hollow: bool, tilt: float, rolling_friction: float | None = None):
    """Fit s(t) of a ball released on the plate tilted by ``tilt`` (rad); return acceleration
    along the slope and the median ratio of rim speed to centre speed (1 = pure rolling)."""
    ball = BallConfig(hollow=hollow)
    if rolling_friction is not None:
        ball = replace(ball, rolling_friction=rolling_friction)
    cfg = ScenarioConfig(ball=ball)
    world = World(cfg, np.random.default_rng(0))
    robot = world.robot
    q = robot.home.copy()
    q[4] += tilt
    controller = JointController(robot, DynamicsModel.from_config(robot, cfg), cfg.controller)
    controller.set_trajectory(JointTrajectory.hold(q))
    p, R = robot.fk(q)
    normal = R[:, 2]
    downhill = np.cross(normal, np.cross([0.0, 0.0, -1.0], normal))
    downhill /= np.linalg.norm(downhill)
    start = p - 0.12 * downhill + normal * cfg.ball.radius
    world.reset(q=q, ball_position=start)
    loop = ControlLoop(world, controller)
    times, s, spin = [], [], []
    for _ in range(round(0.4 / world.timestep)):
        loop.step()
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


def test_rolling_friction_slows_the_roll_as_configured():
    # a 10x larger rolling friction makes its effect (a quarter of the slope's pull at 10 deg)
    # big enough that the test could not pass with rolling friction ignored
    tilt = np.radians(10.0)
    acceleration, rolling_ratio, cfg = roll_on_tilted_plate(True, tilt, rolling_friction=0.005)
    resistance = cfg.ball.rolling_friction / cfg.ball.radius * np.cos(tilt)
    expected = cfg.world.gravity * (np.sin(tilt) - resistance) / (1.0 + 2.0 / 3.0)
    frictionless = cfg.world.gravity * np.sin(tilt) / (1.0 + 2.0 / 3.0)
    assert expected < 0.8 * frictionless
    assert acceleration == pytest.approx(expected, rel=0.03)
    # MuJoCo's soft rolling constraint lets the ball creep a little against strong rolling
    # friction (rim speed about 3 % below the centre speed); it still rolls, not slides
    assert rolling_ratio == pytest.approx(1.0, abs=0.05)


def test_torsional_friction_stops_a_spinning_ball():
    """A ball spinning about the vertical on the level floor: the torsional friction torque
    mu_t N decelerates the spin at mu_t m g / I until it stops."""
    cfg = ScenarioConfig()
    world = World(cfg, np.random.default_rng(0))
    world.reset(ball_position=[0.5, 2.0, cfg.ball.radius])
    world.data.qvel[world._ball_dof + 5] = 20.0  # rad/s about z (free joint: body frame = world)
    spins = []
    for _ in range(round(0.3 / world.timestep)):
        world.step(np.zeros(6))
        spins.append(world.truth_ball().angular_velocity[2])
    spins = np.array(spins)
    times = np.arange(1, len(spins) + 1) * world.timestep
    inertia = 2.0 / 3.0 * cfg.ball.mass * cfg.ball.radius**2
    expected = cfg.ball.torsional_friction * cfg.ball.mass * cfg.world.gravity / inertia
    spinning = spins > 2.0
    deceleration = -np.polyfit(times[spinning], spins[spinning], 1)[0]
    assert deceleration == pytest.approx(expected, rel=0.05)


def test_ball_angular_velocity_is_reported_in_the_world_frame():
    cfg = ScenarioConfig()
    world = World(cfg, np.random.default_rng(0))
    world.reset(ball_position=[0.5, 2.0, 1.5])
    a = world._ball_qpos
    world.data.qpos[a + 3 : a + 7] = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0]  # 90 deg x
    b = world._ball_dof
    world.data.qvel[b + 3 : b + 6] = [0.0, 0.0, 5.0]  # body frame: about the ball's own z
    import mujoco

    mujoco.mj_forward(world.model, world.data)
    # the ball's z axis points along world -y after the 90 degree turn about x
    np.testing.assert_allclose(world.truth_ball().angular_velocity, [0.0, -5.0, 0.0], atol=1e-12)
