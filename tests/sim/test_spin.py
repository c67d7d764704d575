"""Spin in the plant (``[ball] spin``): the Magnus force against analytic checks, the spin
decay law, the direction of the lift, the spin-off plant unchanged, ``plant_drag_scale``, and
the throw's ``angular_velocity`` in its JSON form."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from ballcatch.ball import ball_inertia, lift_coefficient, magnus_acceleration
from ballcatch.config import ConfigError, ScenarioConfig, replace
from ballcatch.sim.throws import Throw, ThrowError, throw_from_dict
from ballcatch.sim.world import World, drag_constant

FAR = np.array([3.0, 4.0, 3.0])  # m: free space, away from the robot, above the floor
BACKSPIN = np.array([-4.0 * math.pi, 0.0, 0.0])  # rad/s: 2 rev/s for a ball moving along -y


def _cfg(*, spin=True, drag=True, gravity=True, **ball) -> ScenarioConfig:
    cfg = ScenarioConfig()
    world = replace(cfg.world, drag=drag)
    if "air_density" in ball:
        world = replace(world, air_density=ball.pop("air_density"))
    return replace(cfg, world=world, ball=replace(cfg.ball, spin=spin, **ball))


def _fly(cfg, p0, v0, w0, duration, zero_gravity=False, quat=None):
    """The plant's ball (robot parked at home) for ``duration`` s: times (n,), positions,
    velocities, world angular velocities (n, 3) each."""
    world = World(cfg, np.random.default_rng(0))
    world.reset(ball_position=p0, ball_velocity=v0, ball_angular_velocity=w0)
    if zero_gravity:
        world.model.opt.gravity[:] = 0.0
    if quat is not None:  # the same state with the ball body turned: body-frame spin differs
        a, b = world._ball_qpos, world._ball_dof
        world.data.qpos[a + 3 : a + 7] = quat
        R = Rotation.from_quat(quat, scalar_first=True).as_matrix()
        world.data.qvel[b + 3 : b + 6] = R.T @ np.asarray(w0, dtype=float)
        mujoco.mj_forward(world.model, world.data)
    q0 = world.truth_joints()[0]
    times, p, v, w = [], [], [], []
    for _ in range(round(duration / world.timestep)):
        # hold the arm still (its joints are not what is tested), then step the ball
        world.data.qpos[world._qpos] = q0
        world.data.qvel[world._dof] = 0.0
        world.step(np.zeros(6))
        state = world.truth_ball()
        times.append(world.time)
        p.append(state.position)
        v.append(state.velocity)
        w.append(state.angular_velocity)
    return np.array(times), np.array(p), np.array(v), np.array(w)


# ---- the formula ---------------------------------------------------------------------------


def test_magnus_acceleration_is_the_lift_formula():
    cfg = _cfg()
    ball, world = cfg.ball, cfg.world
    v = np.array([0.0, -5.0, 0.0])
    w = np.array([-12.0, 0.0, 0.0])  # perpendicular to v: omega_hat x v_hat = +z
    S = ball.radius * 12.0 / 5.0
    c_l = ball.lift_slope * S / (1.0 + ball.lift_slope * S / ball.lift_max)
    expected = 0.5 * world.air_density * math.pi * ball.radius**2 * c_l * 25.0 / ball.mass
    np.testing.assert_allclose(magnus_acceleration(v, w, ball, world), [0, 0, expected])
    assert lift_coefficient(S, ball) == pytest.approx(c_l)
    # a spin axis along the velocity gives no lift; a tilted one only its perpendicular part
    np.testing.assert_allclose(magnus_acceleration(v, [0, 7.0, 0], ball, world), 0, atol=1e-15)
    tilted = magnus_acceleration(v, [-12.0, 5.0, 0.0], ball, world)
    assert tilted[0] == tilted[1] == 0.0 and 0.0 < tilted[2]
    np.testing.assert_array_equal(magnus_acceleration(np.zeros(3), w, ball, world), 0.0)
    np.testing.assert_array_equal(magnus_acceleration(v, np.zeros(3), ball, world), 0.0)
    # C_L ~ a S at low spin and tends to C_L,max
    assert lift_coefficient(1e-6, ball) == pytest.approx(ball.lift_slope * 1e-6, rel=1e-5)
    assert lift_coefficient(1e6, ball) == pytest.approx(ball.lift_max, rel=1e-5)


# ---- the plant against analytic flights ------------------------------------------------------


def test_pure_magnus_flight_is_a_circle_of_radius_v2_over_a():
    """No gravity, no drag, no spin decay, spin along z, velocity horizontal: the Magnus
    acceleration is constant in size and perpendicular to v, so the ball runs a horizontal
    circle of radius |v|^2 / |a_M| at the rate kappa = |a_M| / |v|."""
    v0, w0 = np.array([0.0, -5.0, 0.0]), np.array([0.0, 0.0, 20.0])
    z = np.array([0.0, 0.0, 1.0])
    errors = {}
    for dt in (5e-4, 1e-4):
        cfg = _cfg(drag=False, air_density=100.0, spin_decay_time=1e9)  # dense air: tight
        cfg = replace(cfg, world=replace(cfg.world, timestep=dt))
        a_m = float(np.linalg.norm(magnus_acceleration(v0, w0, cfg.ball, cfg.world)))
        radius, kappa = 25.0 / a_m, a_m / 5.0
        assert 0.5 < radius < 2.0  # a real turn (here ~250 deg) within the second flown
        times, p, v, _ = _fly(cfg, FAR, v0, w0, 1.0, zero_gravity=True)
        c, s = np.cos(kappa * times), np.sin(kappa * times)
        v_exact = np.stack([c * v0[0] - s * v0[1], s * v0[0] + c * v0[1], 0 * c], axis=1)
        p_exact = FAR + np.cross(z, v0 - v_exact) / kappa
        centre = FAR + radius * np.cross(z, v0) / 5.0
        errors[dt] = np.max(np.linalg.norm(p - p_exact, axis=1))
        np.testing.assert_allclose(np.linalg.norm(p - centre, axis=1), radius, rtol=0.01)
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), 5.0, rtol=0.01)
        np.testing.assert_array_equal(p[:, 2], FAR[2])
    # MuJoCo's steps are first order: the gap to the circle shrinks with the timestep
    assert errors[1e-4] < 2.5e-3  # m, over 5 m of arc
    assert 3.0 < errors[5e-4] / errors[1e-4] < 7.0


def _reference(cfg, p0, v0, w0, times):
    """The flight ODE written out here (gravity, drag, Magnus, exponential spin decay),
    integrated tightly by scipy: positions (n, 3)."""
    ball, world = cfg.ball, cfg.world
    g = np.array([0.0, 0.0, -world.gravity])
    k = drag_constant(cfg) * ball.plant_drag_scale
    area = math.pi * ball.radius**2

    def rhs(_, y):
        v, w = y[3:6], y[6:9]
        speed, rate = np.linalg.norm(v), np.linalg.norm(w)
        if not ball.spin:
            return np.concatenate([v, g - k * speed * v, 0.0 * w])
        c_l = lift_coefficient(ball.radius * rate / speed, ball)
        lift = 0.5 * world.air_density * area * c_l * speed / rate / ball.mass * np.cross(w, v)
        return np.concatenate([v, g - k * speed * v + lift, -w / ball.spin_decay_time])

    y0 = np.concatenate([p0, v0, w0])
    sol = solve_ivp(rhs, (0.0, times[-1]), y0, t_eval=times, rtol=1e-11, atol=1e-12)
    return sol.y[:3].T


@pytest.mark.parametrize(
    "w0",
    [BACKSPIN, np.array([0.0, 0.0, 3.0 * 2 * math.pi]), np.array([-8.0, 3.0, 10.0])],
    ids=["backspin-2rps", "sidespin-3rps", "oblique"],
)
def test_the_plant_flies_the_spin_ode(w0):
    """With gravity, drag, Magnus and a short spin decay (0.5 s, so that it matters): the
    plant's flight is the ODE's, and the deflection spin adds is the ODE's to 2 %."""
    cfg = _cfg(spin_decay_time=0.5, air_density=3.0)  # denser air: a deflection of centimetres
    off = _cfg(spin=False, air_density=3.0)
    v0 = np.array([0.2, -4.5, 2.8])
    times, p, _, _ = _fly(cfg, FAR, v0, w0, 0.8)
    _, p_off, _, _ = _fly(off, FAR, v0, w0, 0.8)
    ref = _reference(cfg, FAR, v0, w0, times)
    ref_off = _reference(off, FAR, v0, w0, times)
    assert np.max(np.linalg.norm(p - ref, axis=1)) < 3e-3  # m: MuJoCo's first-order steps
    deflection, ref_deflection = p - p_off, ref - ref_off
    size = np.linalg.norm(ref_deflection[-1])
    assert size > 0.03  # m: the case tests something
    assert np.linalg.norm(deflection[-1] - ref_deflection[-1]) < 0.02 * size


def test_spin_decays_as_the_law_says():
    """omega(t) = omega_0 exp(-t / tau) in the plant (tau 0.5 s), for a ball body turned away
    from the world frame (MuJoCo's free-joint spin is in the body frame)."""
    cfg = _cfg(spin_decay_time=0.5)
    w0 = np.array([-10.0, 4.0, 6.0])
    quat = Rotation.from_euler("xyz", [0.4, -0.9, 1.3]).as_quat(scalar_first=True)
    times, _, _, w = _fly(cfg, FAR, [0.0, -4.5, 2.8], w0, 0.6, quat=quat)
    expected = w0 * np.exp(-times / 0.5)[:, None]
    np.testing.assert_allclose(w, expected, rtol=2e-3, atol=1e-9)
    assert ball_inertia(cfg.ball) > 0.0


def test_a_turned_ball_body_flies_the_same():
    """The Magnus force uses the world-frame spin: the same state with the ball body turned
    flies the same path (it would not if the body-frame spin were taken as the world's)."""
    cfg = _cfg(air_density=3.0)
    w0 = np.array([-10.0, 4.0, 6.0])
    quat = Rotation.from_euler("xyz", [0.4, -0.9, 1.3]).as_quat(scalar_first=True)
    _, p, _, _ = _fly(cfg, FAR, [0.0, -4.5, 2.8], w0, 0.6)
    _, p_turned, _, _ = _fly(cfg, FAR, [0.0, -4.5, 2.8], w0, 0.6, quat=quat)
    np.testing.assert_allclose(p_turned, p, atol=1e-6)
    _, p_off, _, _ = _fly(_cfg(spin=False, air_density=3.0), FAR, [0.0, -4.5, 2.8], w0, 0.6)
    assert np.linalg.norm(p[-1] - p_off[-1]) > 0.01  # the spin moved the ball


def test_backspin_lifts_topspin_drops_sidespin_turns():
    """For a ball moving along -y, backspin is omega along -x (the top of the ball moves
    back, +y): F ~ omega x v points up."""
    v0 = np.array([0.0, -5.0, 2.0])
    cfg = _cfg()
    _, p_none, _, _ = _fly(_cfg(spin=False), FAR, v0, None, 0.5)
    _, p_back, _, _ = _fly(cfg, FAR, v0, BACKSPIN, 0.5)
    _, p_top, _, _ = _fly(cfg, FAR, v0, -BACKSPIN, 0.5)
    _, p_side, _, _ = _fly(cfg, FAR, v0, [0.0, 0.0, 4.0 * math.pi], 0.5)  # counter-clockwise
    lift = p_back[-1] - p_none[-1]
    assert lift[2] > 0.01 and abs(lift[0]) < 1e-9  # m: 2 rev/s, 0.5 s
    assert (p_top[-1] - p_none[-1])[2] < -0.01
    side = p_side[-1] - p_none[-1]
    assert side[0] > 0.01 and abs(side[2]) < 0.1 * side[0]  # omega_z x (-y) = +x


def test_spin_off_leaves_the_plant_unchanged():
    """``spin = true`` with no spin flies exactly like ``spin = false`` (the same bits), and
    ``spin = false`` (the default) flies a spinning ball like one without spin (to MuJoCo's
    rounding: its free joint couples the turning body into the sums), with no decay. (The
    closed-loop episodes of the default are the golden ones of tests/robot/test_mount.py.)"""
    v0 = [0.2, -4.5, 2.8]
    _, p_plain, v_plain, _ = _fly(_cfg(spin=False), FAR, v0, None, 0.4)
    _, p_on, v_on, _ = _fly(_cfg(spin=True), FAR, v0, None, 0.4)
    np.testing.assert_array_equal(p_on, p_plain)
    np.testing.assert_array_equal(v_on, v_plain)
    _, p_spun, v_spun, w_spun = _fly(_cfg(spin=False), FAR, v0, BACKSPIN, 0.4)
    np.testing.assert_allclose(p_spun, p_plain, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v_spun, v_plain, rtol=0, atol=1e-12)
    np.testing.assert_allclose(w_spun[-1], BACKSPIN, rtol=0, atol=1e-12)


def test_plant_drag_scale_2_doubles_the_drag_deceleration():
    """The horizontal deceleration of a level throw (only drag acts along y) doubles; the
    controller side's drag constant stays the configured ball's."""
    v0 = [0.0, -8.0, 0.0]
    decel = {}
    for scale in (1.0, 2.0):
        cfg = _cfg(spin=False, plant_drag_scale=scale)
        times, _, v, _ = _fly(cfg, FAR, v0, None, 5e-4)  # one step: the force at v0
        decel[scale] = (v[0, 1] - v0[1]) / times[0]
        assert drag_constant(cfg) == drag_constant(ScenarioConfig())
    k = drag_constant(ScenarioConfig())
    assert decel[1.0] == pytest.approx(k * 64.0, rel=1e-6)
    assert decel[2.0] == pytest.approx(2.0 * k * 64.0, rel=1e-6)


# ---- the throw's JSON form -------------------------------------------------------------------


def test_a_throw_with_spin_round_trips_through_json():
    spun = Throw(np.array([0.5, 2.4, 1.4]), np.array([0.0, -3.5, 2.7]), {}, BACKSPIN)
    data = spun.to_dict()
    assert data["angular_velocity"] == pytest.approx(BACKSPIN.tolist())
    back = throw_from_dict(data)
    np.testing.assert_array_equal(back.angular_velocity, BACKSPIN)
    np.testing.assert_array_equal(back.velocity, spun.velocity)
    plain = Throw(spun.position, spun.velocity)
    assert "angular_velocity" not in plain.to_dict()  # the files of spin-free throws unchanged
    np.testing.assert_array_equal(throw_from_dict(plain.to_dict()).angular_velocity, 0.0)


@pytest.mark.parametrize(
    "value, reason",
    [
        ([float("nan"), 0.0, 0.0], "expected three finite numbers"),
        ([1.0, 2.0], "expected three finite numbers"),
        ([0.0, 250.0, 0.0], "must be <= 200 rad/s"),
        ("fast", "expected three finite numbers"),
    ],
)
def test_a_bad_angular_velocity_is_refused_with_the_field_named(value, reason):
    data = {"position": [0.5, 2.4, 1.4], "velocity": [0.0, -3.5, 2.7], "angular_velocity": value}
    with pytest.raises(ThrowError) as error:
        throw_from_dict(data, "t.json")
    assert error.value.field_path == "t.json.angular_velocity"
    assert reason in str(error.value)


def test_the_oracles_true_flight_is_the_plants_with_spin_and_drag_scale():
    from ballcatch.estimation.prediction import DragPrediction
    from ballcatch.evaluation.oracle import true_flight
    from ballcatch.sim.flight import PlantFlight

    cfg = _cfg(plant_drag_scale=1.5, spin_decay_time=2.0)
    v0 = np.array([0.2, -4.5, 2.8])
    throw = Throw(FAR, v0, {}, BACKSPIN)
    flight = true_flight(cfg, throw)
    assert isinstance(flight, PlantFlight)
    times, p, _, w = _fly(cfg, FAR, v0, BACKSPIN, 0.8)
    assert np.max(np.linalg.norm(flight.position(times) - p, axis=1)) < 3e-3  # m
    np.testing.assert_allclose(flight.full_state(times)[:, 6:], w, rtol=1e-3, atol=1e-9)
    spin_free = true_flight(cfg, Throw(FAR, v0))
    assert isinstance(spin_free, DragPrediction)
    assert spin_free.drag_k == pytest.approx(1.5 * drag_constant(cfg))
    unspun = true_flight(_cfg(spin=False), throw)  # spin off: the spin does nothing
    assert isinstance(unspun, DragPrediction)


# ---- distributions with spin -----------------------------------------------------------------


def test_a_distribution_with_spin_draws_the_same_releases_and_backspin_in_its_range():
    from ballcatch.sim.distributions import CLOSE, PAPER, ThrowDistribution, spin_axis

    for base in (PAPER, CLOSE):
        spun = dataclasses.replace(base, spin_rps=(1.0, 3.0))
        tilted = dataclasses.replace(base, spin_rps=(1.0, 3.0), spin_tilt_deg=30.0)
        for i in range(20):
            plain, throw = base.throw(5, i), spun.throw(5, i)
            np.testing.assert_array_equal(throw.position, plain.position)
            np.testing.assert_array_equal(throw.velocity, plain.velocity)
            np.testing.assert_array_equal(plain.angular_velocity, 0.0)
            rate = np.linalg.norm(throw.angular_velocity) / (2 * math.pi)
            assert 1.0 <= rate <= 3.0
            # backspin: a horizontal axis perpendicular to the flight, the top turning back
            w, v = throw.angular_velocity, throw.velocity
            assert abs(w[2]) < 1e-12 and abs(w[:2] @ v[:2]) < 1e-9
            assert np.cross(w, [v[0], v[1], 0.0])[2] > 0.0  # lift on the horizontal motion
            t = tilted.throw(5, i).angular_velocity
            assert np.linalg.norm(t) == pytest.approx(np.linalg.norm(w), rel=1e-12)  # same draw
            assert abs(math.degrees(math.asin(t[2] / np.linalg.norm(t)))) <= 30.0
        assert ThrowDistribution.from_dict(tilted.to_dict()) == tilted
    assert "spin_rps" not in PAPER.to_dict()  # a spin-free distribution's file as before
    bad = [{"spin_rps": (-5.0, -1.0)}, {"spin_rps": (100.0, 200.0)},  # -5: would be topspin
           {"spin_rps": (1.0, 2.0), "spin_tilt_deg": math.nan},
           {"spin_rps": (1.0, 2.0), "spin_tilt_deg": -1e9}]  # fmt: skip
    for fields in bad:
        with pytest.raises(ConfigError, match=list(fields)[-1]):
            dataclasses.replace(PAPER, **fields)
    np.testing.assert_allclose(spin_axis(np.array([0.0, -3.0, 2.0])), [-1.0, 0.0, 0.0])


def test_the_human_distribution_is_a_persons_spinning_toss_and_its_scenario_spins_the_ball():
    from pathlib import Path

    from ballcatch.config import load_config
    from ballcatch.sim.distributions import DISTRIBUTIONS, HUMAN
    from ballcatch.sim.throws import AIM_LOW

    assert DISTRIBUTIONS["human"] is HUMAN
    throws = HUMAN.sample(200, seed=28)
    y = np.array([t.position[1] for t in throws])
    assert np.all(y > AIM_LOW[1]) and 1.0 < np.percentile(y, 5) and np.percentile(y, 95) < 3.3
    for t in throws:
        rate = np.linalg.norm(t.angular_velocity) / (2 * math.pi)
        assert 0.5 <= rate <= 3.0
        w = t.angular_velocity
        assert math.degrees(math.asin(abs(w[2]) / np.linalg.norm(w))) <= 25.0 + 1e-9
    configs = Path(__file__).resolve().parents[2] / "configs"
    assert load_config(configs / "human.toml").ball.spin


def test_an_episode_flies_the_throws_spin_and_reports_it(lut_table):
    """The closed loop with ``[ball] spin`` and a spinning toss: the plant's ball leaves with the
    throw's spin and flies the spin flight until the plate; result.json's throw has it."""
    from ballcatch.sim.episode import run_episode
    from ballcatch.sim.flight import PlantFlight
    from ballcatch.sim.throws import DEFAULT_THROWS

    cfg = _cfg()
    toss = DEFAULT_THROWS["toss"]
    throw = Throw(toss.position, toss.velocity, {}, BACKSPIN)
    episode = run_episode(cfg, throw, seed=3, perception="projected", table=lut_table)
    assert episode.result.throw["angular_velocity"] == pytest.approx(BACKSPIN.tolist())
    t, ball = episode.log[:, 0], episode.log[:, 1:4]
    early = t < 0.4  # before any contact with the plate
    flight = PlantFlight(cfg, 0.0, throw.position, throw.velocity, BACKSPIN)
    plain = PlantFlight(_cfg(spin=False), 0.0, throw.position, throw.velocity, BACKSPIN)
    gap = np.max(np.linalg.norm(ball[early] - flight.position(t[early]), axis=1))
    spin_free_gap = np.max(np.linalg.norm(ball[early] - plain.position(t[early]), axis=1))
    # 1 mm: MuJoCo's first-order steps (g t dt / 2 at 0.4 s); the spin moved the ball 3.7 mm
    assert gap < 1.5e-3 and spin_free_gap > 3e-3  # m
