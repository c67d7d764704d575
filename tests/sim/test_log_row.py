"""The plant's per-period reads in plain floats: the log row, the sensor reading and the drag
force hold the numpy formulas they replaced to the bit (the row where numpy sums plainly, as
it does with this lock's OpenBLAS here; to 1e-12 where another BLAS sums otherwise)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from ballcatch.config import RobotConfig, ScenarioConfig, replace
from ballcatch.sim.episode import _log_row
from ballcatch.sim.episode_log import log_columns
from ballcatch.sim.world import World, _as_slice


class _Reference:
    """A catcher's stand-in: the reference it would log."""

    def __init__(self, q_ref: np.ndarray) -> None:
        self.q_ref = q_ref

    def reference(self, t: float):
        return self.q_ref.copy(), np.zeros_like(self.q_ref), np.zeros_like(self.q_ref)


def _numpy_row(world: World, q_ref: np.ndarray, tau: np.ndarray, saturated: np.ndarray) -> list:
    """The log row as the numpy formulas computed it (the reference of `_log_row`)."""
    ball = world.truth_ball()
    p_plate, R_plate = world.truth_plate_pose()
    v_plate, v_under_ball = world.truth_plate_point_velocities((p_plate, ball.position))
    q, _ = world.truth_joints()
    contacts = world.truth_ball_contacts()
    r = ball.position - p_plate
    gap = float(r @ R_plate[:, 2]) - world.cfg.ball.radius
    offset = float(np.linalg.norm(r - (r @ R_plate[:, 2]) * R_plate[:, 2]))
    relative = float(np.linalg.norm(ball.velocity - v_under_ball))
    local = R_plate.T @ r
    return [
        world.time, *ball.position, *ball.velocity, *p_plate, *R_plate[:, 2], *v_plate, *q,
        *q_ref, *tau, float("plate" in contacts), float("floor" in contacts),
        float(np.count_nonzero(saturated)), gap, offset, relative, float(local[0]),
        float(local[1]),
    ]  # fmt: skip


def _random_state(world: World, rng: np.random.Generator, on_plate: bool) -> None:
    """The arm somewhere about its ready pose, moving; the ball near the plate (resting on it:
    ``on_plate``), moving; positions and contacts computed (mj_forward)."""
    robot = world.robot
    q = robot.ready + rng.normal(0.0, 0.3, robot.n_joints)
    p_plate, R_plate = robot.fk(q)
    normal = R_plate[:, 2]
    lift = world.cfg.ball.radius - (1e-3 if on_plate else -rng.uniform(0.0, 0.3))
    lateral = R_plate[:, :2] @ rng.normal(0.0, 0.05, 2)
    world.reset(
        q=q,
        qd=rng.normal(0.0, 1.0, robot.n_joints),
        ball_position=p_plate + lift * normal + lateral,
        ball_velocity=rng.normal(0.0, 2.0, 3),
    )
    world.data.time = rng.uniform(0.0, 3.0)


def _numpy_sums_plainly() -> bool:
    """Whether numpy's 3-vector dot, norm and (3, 3) product on this machine give the plain
    left-to-right sums' bits (the row's floats are written in that order; a BLAS that sums
    with fused multiply-adds gives other last bits)."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        R, r = rng.normal(size=(3, 3)), rng.normal(size=3)
        plain = [R[0, j] * r[0] + R[1, j] * r[1] + R[2, j] * r[2] for j in range(3)]
        if (R.T @ r).tolist() != plain or float(r @ R[:, 2]) != plain[2]:
            return False
        if float(np.linalg.norm(r)) != math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]):
            return False
    return True


def _expect_row(row: np.ndarray, expected: np.ndarray) -> None:
    if _numpy_sums_plainly():
        assert row.tobytes() == expected.tobytes()
    else:  # the same formulas, numpy's sums in another order on this machine
        np.testing.assert_allclose(row, expected, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("on_plate", [False, True])
def test_the_log_row_is_the_numpy_formulas_to_the_bit(cfg, on_plate):
    world = World(cfg, np.random.default_rng(0))
    rng = np.random.default_rng(11)
    n = world.robot.n_joints
    row = np.empty(len(log_columns(n)))
    for _ in range(40):
        _random_state(world, rng, on_plate)
        q_ref, tau = rng.normal(0.0, 1.0, n), rng.normal(0.0, 50.0, n)
        saturated = rng.random(n) < 0.3
        _log_row(row, world, _Reference(q_ref), tau, saturated)
        _expect_row(row, np.array(_numpy_row(world, q_ref, tau, saturated)))
    if on_plate:
        assert world.truth_ball_contacts() == {"plate"}


def _numpy_sense(world: World, rng: np.random.Generator):
    """(q, qd, force, torque) as one draw per noisy quantity gave them (the reference of
    `World.sense`)."""
    robot_cfg, data = world.cfg.robot, world.data
    q = data.qpos[world._qpos].copy()
    qd = data.qvel[world._dof].copy()
    a, b = world.model.sensor("ft_force").adr[0], world.model.sensor("ft_torque").adr[0]
    force = data.sensordata[a : a + 3] + world.ft_bias[0]
    torque = data.sensordata[b : b + 3] + world.ft_bias[1]
    for value, std in (
        (q, robot_cfg.encoder_position_noise),
        (qd, robot_cfg.encoder_velocity_noise),
        (force, robot_cfg.ft_force_noise),
        (torque, robot_cfg.ft_torque_noise),
    ):
        if std > 0.0:
            value += rng.normal(0.0, std, value.shape)
    return q, qd, force, torque


@pytest.mark.parametrize(
    "noise",
    [
        {},  # the default: F/T noise only
        dict(encoder_position_noise=1e-3, encoder_velocity_noise=2e-3, ft_force_bias=0.3),
        dict(encoder_position_noise=1e-3, ft_force_noise=0.0, ft_torque_bias=0.01),
        dict(ft_force_noise=0.0, ft_torque_noise=0.0),
    ],
)
def test_the_sensor_reading_draws_the_noise_of_a_draw_per_quantity(noise):
    cfg = ScenarioConfig(robot=RobotConfig(**noise))
    world = World(cfg, np.random.default_rng(5))
    state = np.random.default_rng(2)
    for _ in range(5):
        _random_state(world, state, on_plate=False)
        before = np.random.default_rng()
        before.bit_generator.state = world.rng.bit_generator.state
        expected = _numpy_sense(world, before)
        sensors = world.sense()
        for got, want in zip(
            (sensors.q, sensors.qd, sensors.force, sensors.torque), expected, strict=True
        ):
            assert got.tobytes() == want.tobytes()
        assert world.rng.bit_generator.state == before.bit_generator.state
        assert sensors.t == world.time


def test_the_drag_force_is_the_numpy_formula_to_the_bit(cfg):
    world = World(
        replace(cfg, ball=replace(cfg.ball, plant_drag_scale=1.3)), np.random.default_rng(0)
    )
    rng = np.random.default_rng(4)
    b = world.model.joint("ball").dofadr[0]
    k_m = -world._drag_k * world.cfg.ball.mass
    for _ in range(20):
        world.reset(ball_position=[0.5, 2.0, 1.5], ball_velocity=rng.normal(0.0, 5.0, 3))
        v = world.data.qvel[b : b + 3].copy()
        speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        world.step(np.zeros(world.robot.n_joints))
        force = world.data.xfrc_applied[world.model.body("ball").id, :3]
        assert force.tobytes() == (k_m * speed * v).tobytes()


def test_consecutive_indices_read_as_a_slice():
    assert _as_slice(np.array([3, 4, 5])) == slice(3, 6)
    np.testing.assert_array_equal(_as_slice(np.array([0, 2, 3])), [0, 2, 3])
    data = mujoco.MjData(World(ScenarioConfig(), np.random.default_rng(0)).model)
    assert np.shares_memory(data.qpos[_as_slice(np.arange(6))], data.qpos)


def test_the_truth_views_follow_the_plant_and_are_read_only(cfg):
    world = World(cfg, np.random.default_rng(0))
    world.reset(ball_position=[0.5, 2.0, 1.5], ball_velocity=[0.0, -3.0, 3.0])
    for _ in range(10):
        world.step(np.zeros(world.robot.n_joints))
    views = world.truth_views
    ball = world.truth_ball()
    np.testing.assert_array_equal(views.ball_position, ball.position)
    np.testing.assert_array_equal(views.ball_velocity, ball.velocity)
    p, R = world.truth_plate_pose()
    np.testing.assert_array_equal(views.plate_position, p)
    np.testing.assert_array_equal(views.plate_rotation, R)
    with pytest.raises(ValueError):
        views.ball_position[0] = 0.0
    world.data.qpos[world.model.joint("ball").qposadr[0]] = 1.25  # MuJoCo's stays writeable
    assert views.ball_position[0] == 1.25
