"""The safety supervisor on the controller side, driven with synthetic sensor values: each check
trips on its violation and not on a normal state, the protective stop brings every joint to
rest within its limits (in the plan and in the plant), and the judged violations."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.config import ConfigError, SafetyConfig, ScenarioConfig, config_from_dict, replace
from ballcatch.control.joint_controller import ControlOutput, JointController
from ballcatch.control.safety import CHECKS, ProtectiveStop, SafetySupervisor
from ballcatch.robot import DynamicsModel
from ballcatch.sensors import RobotSensors
from ballcatch.sim.episode import LOG_COLUMNS
from ballcatch.sim.safety_judge import safety_violations

ZERO = np.zeros(6)


@pytest.fixture(scope="module")
def setup(robot):
    cfg = ScenarioConfig()
    dynamics = DynamicsModel.from_config(robot, cfg, np.random.default_rng(0))
    return cfg, JointController(robot, dynamics, cfg.controller)


def sensors(t, q, qd=ZERO):
    return RobotSensors(t=t, q=np.asarray(q, float), qd=np.asarray(qd, float),
                        force=np.zeros(3), torque=np.zeros(3))  # fmt: skip


def supervisor(robot, setup, **safety):
    cfg, controller = setup
    return SafetySupervisor(replace(cfg.safety, **safety), robot, controller)


def test_a_normal_state_passes_unchanged_and_counts_nothing(robot, setup):
    sup = supervisor(robot, setup)
    _, controller = setup
    for k in range(200):  # the ready pose held, measurements arriving every 6.7 ms
        t = k * 0.001
        if k % 7 == 0:
            sup.on_measurement(t)
        s = sensors(t, robot.ready)
        out = controller.torque(s, robot.ready, ZERO, ZERO)
        assert sup.supervise(s, robot.ready, ZERO, out, expecting_measurements=True) is out
    assert not sup.tripped and sup.event is None and set(sup.counts.values()) == {0}
    assert sup.summary()["checks"] == dict.fromkeys(CHECKS, 0)


def _fold(robot, **joints):
    q = robot.ready.copy()
    for name, value in joints.items():
        q[int(name[1]) - 1] = value
    return q


@pytest.mark.parametrize(
    ("case", "kind", "source", "quantity"),
    [
        ("commanded_range", "joint_range", "commanded", "joint5"),
        ("measured_range", "joint_range", "measured", "joint2"),
        ("commanded_speed", "joint_speed", "commanded", "joint3"),
        ("measured_speed", "joint_speed", "measured", "joint1"),
        ("sent_torque", "torque", "commanded", "joint4"),
        ("floor", "floor", "measured", "plate"),
        ("keep_out", "keep_out", "measured", "plate"),
    ],
)
def test_each_check_trips_on_its_violation(robot, setup, case, kind, source, quantity):
    _, controller = setup
    lower, upper = robot.joint_limits.T
    q, q_d, qd, qd_d = robot.ready.copy(), robot.ready.copy(), ZERO.copy(), ZERO.copy()
    if case == "commanded_range":
        q_d[4] = upper[4] + 1e-4
    elif case == "measured_range":
        q[1] = lower[1] - 0.011  # beyond the 0.01 rad margin (the command inside)
    elif case == "commanded_speed":
        qd_d[2] = -1.06 * robot.velocity_limits[2]
    elif case == "measured_speed":
        qd[0] = 1.06 * robot.velocity_limits[0]
    elif case == "floor":
        q = q_d = _fold(robot, q2=1.5)  # the plate 4 mm above the floor
    elif case == "keep_out":
        q = q_d = np.array([0.0, -0.6, 2.45, 0.0, 1.5, 0.0])  # 0.15 m from the axis, 0.55 m up
    s = sensors(0.5, q, qd)
    out = controller.torque(s, q_d, qd_d, ZERO)
    if case == "sent_torque":
        tau = out.tau.copy()
        tau[3] = 1.01 * robot.torque_limits[3]
        out = ControlOutput(tau=tau, saturated=out.saturated, demanded=tau)
    sup = supervisor(robot, setup)
    stopped = sup.supervise(s, q_d, qd_d, out)
    assert sup.tripped and stopped is not out
    event = sup.event
    assert (event.kind, event.source, event.quantity) == (kind, source, quantity)
    assert event.t == 0.5 and sup.counts[kind] >= 1
    assert sup.summary()["first_event"]["kind"] == kind
    assert sup.stop is not None and sup.stop.t0 == 0.5


def test_the_margins_let_normal_excursions_pass(robot, setup):
    _, controller = setup
    upper = robot.joint_limits[:, 1]
    q = robot.ready.copy()
    q[4] = upper[4] + 0.009  # measured, within the 0.01 rad margin past the range
    qd = 1.04 * robot.velocity_limits * np.array([1, -1, 1, -1, 1, -1])  # within 5 %
    s = sensors(0.2, q, qd)
    q_d = np.minimum(q, upper)  # commanded: at the range's end
    out = controller.torque(s, q_d, qd, ZERO)
    sup = supervisor(robot, setup)
    assert sup.supervise(s, q_d, qd, out) is out and not sup.tripped


def test_a_demanded_torque_beyond_its_limit_trips_only_when_it_lasts(robot, setup):
    sup = supervisor(robot, setup)
    limit = robot.torque_limits
    demanded = ZERO.copy()
    demanded[1] = 2.3 * limit[1]  # as the plans ask for a few ms at a re-plan
    sent = np.clip(demanded, -limit, limit)
    out = ControlOutput(tau=sent, saturated=sent != demanded, demanded=demanded)
    rest = ControlOutput(tau=ZERO, saturated=ZERO > 0, demanded=ZERO)
    s = sensors(0.0, robot.ready)
    for k in range(3):  # three bursts of 14 periods (the longest in the default episodes)
        for _ in range(14):
            assert sup.supervise(s, robot.ready, ZERO, out) is out
        sup.supervise(s, robot.ready, ZERO, rest)
    assert not sup.tripped
    for k in range(51):  # 51 ms without a break: beyond the 50 ms allowed
        result = sup.supervise(sensors(k * 0.001, robot.ready), robot.ready, ZERO, out)
    assert sup.tripped and result is not out
    assert (sup.event.kind, sup.event.quantity, sup.event.limit) == ("torque", "joint2", limit[1])
    assert sup.event.t == pytest.approx(0.050)


def test_lost_measurements_trip_only_while_a_catch_expects_them(robot, setup):
    _, controller = setup
    sup = supervisor(robot, setup)
    out = controller.torque(sensors(0.0, robot.ready), robot.ready, ZERO, ZERO)

    def period(t, expecting):
        return sup.supervise(sensors(t, robot.ready), robot.ready, ZERO, out, expecting)

    sup.on_measurement(0.100)
    for k in range(100, 600):  # nothing expected: no measurement needed
        period(k * 0.001, False)
    assert not sup.tripped
    for k in range(600, 840):  # expected from 0.6 s: 0.24 s without one passes
        period(k * 0.001, True)
    assert not sup.tripped
    sup.on_measurement(0.840)
    for k in range(840, 1092):
        period(k * 0.001, True)
    assert sup.tripped
    assert (sup.event.kind, sup.event.quantity) == ("lost_measurements", "gap")
    assert sup.event.t == pytest.approx(1.091) and sup.event.value == pytest.approx(0.251)


def test_the_link_lost_trips_and_only_watching_never_takes_over(robot, setup):
    _, controller = setup
    sup = supervisor(robot, setup)
    sup.on_link_lost(0.3)
    assert sup.tripped and sup.event.kind == "link_lost" and sup.counts["link_lost"] == 1
    watcher = supervisor(robot, setup, enabled=False)
    watcher.on_link_lost(0.3)
    q_d = robot.ready.copy()
    q_d[0] = 9.0
    s = sensors(0.31, robot.ready)
    out = controller.torque(s, q_d, ZERO, ZERO)
    assert watcher.supervise(s, q_d, ZERO, out) is out
    assert not watcher.tripped and watcher.event.kind == "link_lost"
    assert watcher.counts["joint_range"] == 1 and watcher.summary()["tripped"] is False


def _sample(stop, dt=0.001, after=0.2):
    times = np.arange(stop.t0, stop.t_end + after, dt)
    q, qd, qdd = (np.array(x) for x in zip(*(stop.evaluate(t) for t in times), strict=True))
    return times, q, qd, qdd


def test_the_protective_stop_brings_every_joint_to_rest_within_its_limits(robot, setup):
    cfg, controller = setup
    a_max = np.array(cfg.safety.stop_deceleration)
    qd0 = 0.9 * robot.velocity_limits * np.array([1, -1, 1, -1, -1, 1])
    stop = ProtectiveStop.plan(0.4, robot.ready, qd0, robot, a_max, controller.dynamics, 0.9)
    assert stop.within_ranges
    times, q, qd, qdd = _sample(stop)
    assert np.all(np.abs(qdd) <= a_max + 1e-9)  # within the deceleration bounds
    assert robot.within_joint_limits(q).all()
    assert np.allclose(qd[times >= stop.t_end], 0.0) and np.allclose(qdd[times > stop.t_end], 0.0)
    assert np.all(np.diff(np.abs(qd), axis=0) <= 1e-12)  # the speeds only fall
    assert np.all(qd * np.sign(qd0) >= -1e-12)  # no joint turns back
    # synchronised: every joint reaches rest together, one of them at its largest deceleration
    assert np.allclose(stop.durations, stop.durations[0])
    assert stop.t_end - stop.t0 >= np.max(np.abs(qd0) / a_max) - 1e-12
    # the controller model's torque along it within 90 % of the limits (or what the
    # velocity and gravity terms alone need)
    for k in range(0, len(times), 20):
        tau = controller.dynamics.inverse_dynamics(q[k], qd[k], qdd[k])
        bias = controller.dynamics.bias(q[k], qd[k])
        allowed = np.maximum(0.9 * robot.torque_limits, np.abs(bias))
        assert np.all(np.abs(tau) <= 1.05 * allowed)
    # continuous: from the start state, no jumps
    assert np.allclose(q[0], robot.ready) and np.allclose(qd[0], qd0)
    assert np.max(np.abs(np.diff(q, axis=0))) <= np.max(np.abs(qd0)) * 0.001 + 1e-9


def test_a_joint_near_its_range_end_brakes_harder_and_one_that_cannot_is_held_at_it(robot):
    a_max = np.full(6, 20.0)
    upper = robot.joint_limits[4, 1]
    q0 = robot.ready.copy()
    q0[4] = upper - 0.2
    qd0 = np.zeros(6)
    qd0[0], qd0[4] = 4.0, 2.5  # joint 5 needs 15.6 rad/s^2 to stop in 0.2 rad
    stop = ProtectiveStop.plan(0.0, q0, qd0, robot, a_max)
    assert stop.within_ranges
    assert stop.deceleration[4] == pytest.approx(2.5**2 / 0.4)  # harder than synchronised
    assert stop.deceleration[0] == pytest.approx(20.0)
    _, q, _, qdd = _sample(stop)
    assert q[:, 4].max() <= upper + 1e-12 and np.all(np.abs(qdd) <= a_max + 1e-9)
    qd0[4] = 3.5  # would need 30.6 rad/s^2: braking harder is not possible
    stop = ProtectiveStop.plan(0.0, q0, qd0, robot, a_max)
    assert not stop.within_ranges and stop.deceleration[4] == pytest.approx(20.0)
    _, q, _, qdd = _sample(stop)
    assert q[:, 4].max() == pytest.approx(upper) and np.all(np.abs(qdd) <= a_max + 1e-9)
    assert robot.within_joint_limits(q).all()
    assert stop.to_dict()["within_ranges"] is False


def test_the_protective_stop_stops_the_plant_from_a_fast_motion(robot, setup):
    """In the plant: the arm moving fast on every joint when the link is lost; the stop
    tracked by the joint controller brings it to rest inside the ranges."""
    from ballcatch.sim.world import World

    cfg, controller = setup
    world = World(cfg, np.random.default_rng(0))
    qd0 = 0.6 * robot.velocity_limits * np.array([1, -1, 1, -1, -1, 1])
    world.reset(q=robot.ready, qd=qd0)
    sup = SafetySupervisor(cfg.safety, world.robot, controller)
    sup.on_link_lost(0.0)
    speeds, angles = [], []
    for step in range(1600):  # 0.8 s at 2 kHz, control at 1 kHz
        if step % 2 == 0:
            s = world.sense()
            tau = sup.stop_output(s).tau
            speeds.append(np.abs(s.qd))
            angles.append(s.q)
        world.step(tau)
    speeds, angles = np.array(speeds), np.array(angles)
    assert sup.stop.t_end < 0.5
    assert np.all(speeds[-100:] < 0.02)  # at rest over the last 0.1 s
    assert robot.within_joint_limits(angles).all()
    assert sup.counts["joint_range"] == sup.counts["joint_speed"] == 0
    assert np.abs(angles[-1] - sup.stop.evaluate(1.0)[0]).max() < 0.01  # where it planned


def test_the_safety_section_is_validated_with_the_field_named():
    assert ScenarioConfig().safety == SafetyConfig()
    for data, message in (
        ({"measurement_timeout": 0}, "safety.measurement_timeout: must be > 0"),
        ({"stop_deceleration": [1, 2, 3]}, "safety.stop_deceleration: expected 6 numbers"),
        ({"stop_deceleration": [1, 2, 3, 4, 5, -6]}, "safety.stop_deceleration: must be > 0"),
        ({"stop_torque_fraction": 1.5}, "safety.stop_torque_fraction: must be in (0, 1]"),
        ({"enabled": 1}, "safety.enabled: expected true or false"),
        ({"radius": 1}, "safety.radius: unknown key"),
    ):
        with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace("[", r"\[")):
            config_from_dict({"safety": data})


def test_the_judged_violations_count_each_kind_from_the_truth(robot):
    col = {name: i for i, name in enumerate(LOG_COLUMNS)}
    row = np.zeros(len(LOG_COLUMNS))
    row[col["q1"] : col["q6"] + 1] = robot.ready
    p, R = robot.fk(robot.ready)
    row[col["plate_x"] : col["plate_z"] + 1] = p
    row[col["plate_nx"] : col["plate_nz"] + 1] = R[:, 2]
    row[col["tau6"]] = 10.0  # N m, of 25
    log = np.tile(row, (5, 1))
    log[1, col["q5"]] = robot.joint_limits[4, 1] + 0.01
    log[2, col["tau2"]] = -701.0
    log[3, col["plate_z"]] = 0.1  # the plate level: its rim 0.1 m up; tilted 60 deg: below 0
    log[3, col["plate_nx"] : col["plate_nz"] + 1] = [np.sin(1.05), 0.0, np.cos(1.05)]
    log[4, col["plate_x"] : col["plate_z"] + 1] = [0.1, 0.05, 0.4]
    counts = safety_violations(log, robot, SafetyConfig())
    assert counts == {"joint_range": 1, "torque": 1, "floor": 1, "keep_out": 1, "total": 4}
    assert safety_violations(log[:1], robot, SafetyConfig())["total"] == 0
    lowered = robot.torque_limits * np.array([1, 1, 1, 1, 1, 0.3])  # a fault's lowered limit
    assert safety_violations(log[:1], robot, SafetyConfig(), torque_limits=lowered)["torque"] == 1


def test_the_joint_checks_on_floats_find_the_first_joint_numpy_would(rng):
    from ballcatch.control.safety import _joint_outside, _joint_over

    for _ in range(300):
        values = rng.normal(size=6) * rng.choice([0.5, 2.0])
        values[rng.integers(6)] = rng.choice([np.nan, 0.0, -0.0, 1.0])
        lower, upper, limits = -rng.uniform(0.5, 2, 6), rng.uniform(0.5, 2, 6), rng.uniform(0, 2, 6)
        outside = (values < lower) | (values > upper)
        event = _joint_outside(0.1, "measured", values.tolist(), lower.tolist(), upper.tolist())
        if not outside.any():
            assert event is None
        else:
            j = int(np.argmax(outside))
            limit = lower[j] if values[j] < lower[j] else upper[j]
            assert (event.quantity, event.value, event.limit) == (f"joint{j + 1}", values[j], limit)
        over = np.abs(values) > limits
        event = _joint_over(0.1, "torque", "commanded", values.tolist(), limits.tolist())
        if not over.any():
            assert event is None
        else:
            j = int(np.argmax(over))
            signed = float(np.copysign(limits[j], values[j]))
            assert (event.quantity, event.value) == (f"joint{j + 1}", values[j])
            assert event.limit == signed


def _special(rng, values, limits):
    """``values`` with some entries set to NaN, signed zeros or exactly +-their limits."""
    values = values.copy()
    for j in rng.choice(len(values), size=rng.integers(0, 3), replace=False):
        values[j] = rng.choice([np.nan, 0.0, -0.0, limits[j], -limits[j], np.inf])
    return values


def test_the_compiled_flags_send_every_violation_to_the_float_checks(robot, setup, rng):
    """`kernels.safety_flags` leaves out only checks whose float checks find nothing: the
    events of the flagged checks are those of all of them, and the saturation counts follow
    the float update's (NaN and signed zeros included)."""
    from ballcatch.kernels import SAFETY_RANGE, SAFETY_SPEED, SAFETY_TORQUE, SAFETY_WORKSPACE

    every = SAFETY_RANGE | SAFETY_SPEED | SAFETY_TORQUE | SAFETY_WORKSPACE
    low, high = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    flagged = 0
    for k in range(400):
        q = rng.uniform(low - 0.1, high + 0.1)
        # the workspace's limits at the pose's own values now and then: its boundary cases
        p, R = robot.fk(q)
        wrist = robot.wrist_points(q)
        rim = p[2] - robot.plate_radius * np.sqrt(max(0.0, 1.0 - R[2, 2] ** 2))
        floor = rng.choice([rim, wrist[2], np.nextafter(rim, -1), rng.uniform(0.0, 0.5)])
        floor = floor if floor >= 0.0 else 0.1
        radius = rng.choice([np.hypot(p[0], p[1]), np.hypot(wrist[0], wrist[1]), 0.2])
        height = rng.choice([p[2], wrist[2], np.nextafter(p[2], 9), 0.6])
        height = height if height >= 0.0 else 0.6
        sup = supervisor(robot, setup, floor_margin=float(floor), keep_out_radius=float(radius),
                         keep_out_height=float(height), saturation_time=0.003)  # fmt: skip
        ref = supervisor(robot, setup, floor_margin=float(floor), keep_out_radius=float(radius),
                         keep_out_height=float(height), saturation_time=0.003)  # fmt: skip
        for period in range(5):
            t = 0.001 * (5 * k + period)
            q_d = _special(rng, rng.uniform(low - 0.05, high + 0.05), high)
            speed = robot.velocity_limits
            qd_d = _special(rng, rng.uniform(-1.2, 1.2, 6) * speed, speed)
            qd = _special(rng, rng.uniform(-1.2, 1.2, 6) * speed, speed)
            torque = robot.torque_limits
            tau = _special(rng, rng.uniform(-1.1, 1.1, 6) * torque, torque)
            demanded = _special(rng, tau * rng.choice([1.0, 1.5]), torque)
            s = sensors(t, _special(rng, q, high), qd)
            flags = sup._flags(s, q_d, qd_d, tau, demanded)
            ref._count_saturation(demanded.tolist())
            assert sup._saturated_periods.tolist() == ref._saturated_periods.tolist()
            events = sup._flagged(t, flags, s, q_d, qd_d, tau, demanded) if flags else []
            assert events == ref._flagged(t, every, s, q_d, qd_d, tau, demanded)
            flagged += flags != 0
    assert 0 < flagged < 2000


def test_the_compiled_wrist_centre_is_the_solvers(robot, rng):
    """The wrist centre `kernels.safety_flags` takes from the plate's pose has the analytic
    solver's `wrist_points` height, to the bit (seen through the keep-out flag with the
    keep-out's height at it and one step above it)."""
    from ballcatch import kernels

    limits = np.full((7, 6), np.inf)
    limits[0], limits[2] = -np.inf, -np.inf
    d6 = robot.kinematics.geometry.d6
    tested = 0
    for _ in range(300):
        q = rng.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1])
        p, R = robot.fk(q)
        height = robot.wrist_points(q)[2]
        if p[2] <= np.nextafter(height, 9):  # the plate itself would be flagged
            continue
        flags = []
        for top in (height, np.nextafter(height, 9)):
            shape = np.array([0.0, -np.inf, np.inf, top])
            periods = np.zeros(6, dtype=np.int64)
            flags.append(kernels.safety_flags(np.zeros((6, 6)), limits, periods, 0.001, 1.0,
                                              p, R, p, d6, shape))  # fmt: skip
        assert flags == [0, kernels.SAFETY_WORKSPACE]
        tested += 1
    assert tested > 50
