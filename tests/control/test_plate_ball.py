"""The ball-on-plate model: its linearisation, the pivot that cancels the non-minimum-phase zero,
and open-loop tilt steps in the plant against the model's prediction."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.config import ScenarioConfig
from ballcatch.control.joint_controller import JointController
from ballcatch.control.plate_ball import PlateBallModel, rolling_factor
from ballcatch.robot import TOOL_SITE, DynamicsModel
from ballcatch.sim.world import World

BASKETBALL = PlateBallModel(0.119, rolling_factor(hollow=True))


def test_rolling_factors():
    assert rolling_factor(True) == pytest.approx(0.6)
    assert rolling_factor(False) == pytest.approx(5.0 / 7.0)


def test_the_linearisation_matches_the_model_for_small_motions():
    """x'' = k f_n phi + (k h - r_b) phi'' - k s'' against the full expression, for a plate
    tilted by phi about a pivot h above its surface and shifted with s''."""
    m, g, h = BASKETBALL, 9.81, 0.15
    phi, phi_dd, s_dd = 0.01, 3.0, 0.2
    # plate rotated by delta_y = phi: gravity in its frame, the origin's acceleration from the
    # pivot (alpha x (-h z)) and the shift
    g_plate = np.array([g * np.sin(phi), 0.0, -g * np.cos(phi)])
    alpha = np.array([0.0, phi_dd, 0.0])
    a_origin = np.cross(alpha, [0.0, 0.0, -h]) + np.array([s_dd, 0.0, 0.0])
    full = m.acceleration(np.zeros(2), np.zeros(2), g_plate - a_origin, np.zeros(3), alpha)
    c_phi, c_alpha, c_shift = m.linear(g, h)
    assert full[0] == pytest.approx(c_phi * phi + c_alpha * phi_dd + c_shift * s_dd, rel=1e-3)
    assert full[1] == pytest.approx(0.0, abs=1e-12)


def test_the_free_pivot_cancels_the_tilts_own_push():
    m = BASKETBALL
    assert m.free_pivot == pytest.approx(0.119 / 0.6)
    _, c_alpha, _ = m.linear(9.81, m.free_pivot)
    assert c_alpha == pytest.approx(0.0, abs=1e-15)
    _, c_alpha_surface, _ = m.linear(9.81, 0.0)
    assert c_alpha_surface == pytest.approx(-0.119)  # the zero at +sqrt(k g / r_b)


def test_a_spinning_plate_throws_the_ball_outwards():
    """w x (w x r): a plate turning about its normal at w pushes a ball at x outwards with
    k w^2 x."""
    a = BASKETBALL.acceleration(
        np.array([0.05, 0.0]), np.zeros(2), np.array([0.0, 0.0, -9.81]), np.array([0, 0, 2.0])
    )
    assert a[0] == pytest.approx(0.6 * 4.0 * 0.05)


def _tilt_step(pivot_height: float, amplitude: float = 0.03, seconds: float = 0.6):
    """Tilt a held, level plate with a ball at its centre by a smooth step (0.15 s) about a
    pivot; returns the ball's plate-frame x in the plant and as the model predicts it from the
    plate's true motion (and the time, s, from the step's start)."""
    cfg = ScenarioConfig()
    world = World(cfg, np.random.default_rng(0))
    robot = world.robot
    q0 = robot.ik(np.array([0.5, 0.0, 0.9]), np.eye(3))[0]
    controller = JointController(robot, DynamicsModel(robot), cfg.controller)
    p, R = robot.fk(q0)
    world.reset(q=q0, ball_position=p + 0.1195 * R[:, 2])
    J = robot.jacobian(q0)

    def offset(t):  # joint offset of the tilt at t (s after the step's start)
        s = np.clip(t / 0.15, 0.0, 1.0)
        delta = np.array([0.0, amplitude * (10 * s**3 - 15 * s**4 + 6 * s**5), 0.0])
        twist = np.concatenate([R @ np.cross(delta, [0.0, 0.0, -pivot_height]), R @ delta])
        return np.linalg.solve(J, twist)

    import mujoco

    site = world.model.site(TOOL_SITE).id
    t0, dt = 0.3, world.timestep
    rows, tau = [], np.zeros(6)
    for k in range(round((t0 + seconds) / dt)):
        t = world.time
        if k % 2 == 0:
            dq = offset(t - t0) if t >= t0 else np.zeros(6)
            qd = (offset(t - t0 + 1e-3) - dq) / 1e-3 if t >= t0 else np.zeros(6)
            tau = controller.torque(world.sense(), q0 + dq, qd, np.zeros(6)).tau
        world.step(tau)
        ps, Rs = world.truth_plate_pose()
        twist = np.zeros(6)
        mujoco.mj_objectVelocity(world.model, world.data, mujoco.mjtObj.mjOBJ_SITE, site, twist, 0)
        ball = world.truth_ball()
        v_rel = ball.velocity - world.truth_plate_point_velocity(ball.position)
        rows.append((world.time, ps, Rs, twist[:3], Rs.T @ (ball.position - ps), Rs.T @ v_rel))
    t = np.array([r[0] for r in rows])
    P, Rm = np.array([r[1] for r in rows]), np.array([r[2] for r in rows])
    w = np.array([r[3] for r in rows])
    on_plate, v_on = np.array([r[4] for r in rows]), np.array([r[5] for r in rows])
    a = np.gradient(np.gradient(P, t, axis=0), t, axis=0)
    g = np.array([0.0, 0.0, -cfg.world.gravity])
    f = np.einsum("nji,nj->ni", Rm, g - a)
    w_p = np.einsum("nji,nj->ni", Rm, w)
    alpha_p = np.einsum("nji,nj->ni", Rm, np.gradient(w, t, axis=0))
    i0 = np.searchsorted(t, t0)
    model = PlateBallModel(cfg.ball.radius, rolling_factor(cfg.ball.hollow))
    predicted, _ = model.simulate(
        t[i0:], on_plate[i0, :2], v_on[i0, :2], f[i0:], w_p[i0:], alpha_p[i0:]
    )
    return t[i0:] - t0, on_plate[i0:, 0], predicted[:, 0]


@pytest.mark.parametrize("pivot", [0.0, BASKETBALL.free_pivot])
def test_tilt_steps_in_the_plant_follow_the_model(pivot):
    """Open loop, 0.03 rad in 0.15 s: the ball's motion on the plate over 0.6 s, predicted from
    the plate's true motion, within 3 % of its 2-2.4 cm travel (measured: 1 %)."""
    t, simulated, predicted = _tilt_step(pivot)
    assert abs(simulated[-1]) > 0.015
    assert np.max(np.abs(simulated - predicted)) < 0.03 * abs(simulated[-1])
    # about the surface the ball first rolls the wrong way (the non-minimum-phase zero): -2 mm
    # after 0.1 s; about the free pivot it does not
    early = simulated[np.searchsorted(t, 0.1)]
    if pivot == 0.0:
        assert early < -0.001
    else:
        assert early > 0.0


def _acceleration_in_numpy(model, position, velocity, specific_force, omega, alpha):
    """`PlateBallModel.acceleration` as vectors (the form of the module docstring)."""
    k, rb = model.rolling, model.radius
    r = np.array([position[0], position[1], rb])
    v = np.array([velocity[0], velocity[1], 0.0])
    rot = -np.cross(alpha, r) - np.cross(omega, np.cross(omega, r)) - 2.0 * np.cross(omega, v)
    f = np.asarray(specific_force, dtype=float)
    a = k * (f[:2] + rot[:2]) + rb * (1.0 - k) * np.array([-alpha[1], alpha[0]])
    speed = float(np.hypot(velocity[0], velocity[1]))
    pressing = -(f[2] + rot[2])
    if model.rolling_friction > 0.0 and speed > 1e-6 and pressing > 0.0:
        a -= k * model.rolling_friction * pressing / rb * np.asarray(velocity[:2]) / speed
    return a


@pytest.mark.parametrize("friction", [0.0, 0.002])
def test_the_acceleration_is_its_vector_form_bit_for_bit(friction):
    model = PlateBallModel(0.12, rolling_factor(True), friction)
    rng = np.random.default_rng(4)
    for _ in range(500):
        p, v = rng.normal(0.0, 0.05, 2), rng.normal(0.0, 0.3, 2)
        f = rng.normal(0.0, 3.0, 3) + np.array([0.0, 0.0, -9.81])
        omega, alpha = rng.normal(0.0, 2.0, 3), rng.normal(0.0, 50.0, 3)
        expected = _acceleration_in_numpy(model, p, v, f, omega, alpha)
        np.testing.assert_array_equal(model.acceleration(p, v, f, omega, alpha), expected)
