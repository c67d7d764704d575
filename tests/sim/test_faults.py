"""Fault injection: each fault changes what it should (and only that), and its parameters come
from the episode seed. The link kinds' byte faults are checked here against a decoder; their
episodes (through `ballcatch.sim.link_loop`) in tests/evaluation/test_fault_campaign.py. The
safety judge the episodes use is tested in tests/control/test_safety.py."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from ballcatch.config import ScenarioConfig, replace
from ballcatch.perception.camera import stereo_rig
from ballcatch.perception.link import MessageDecoder, encode_heartbeat, encode_measurement
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.perception.stereo import StereoTracker
from ballcatch.robot import DynamicsModel
from ballcatch.sensors import RobotSensors
from ballcatch.sim.faults import (
    CALIBRATION_ROTATION_DEG,
    CALIBRATION_TRANSLATION,
    FAULT_KINDS,
    DistractorSource,
    Fault,
    FaultInjector,
    FaultKind,
    FaultyClock,
    GarbageLink,
    OccludedSource,
    SilentLink,
    draw_fault,
)
from ballcatch.sim.imaging import FrameClock, IdealSource, SyntheticSource
from ballcatch.sim.synthetic import SyntheticImageConfig
from ballcatch.sim.world import World

BALL = np.array([0.5, 1.0, 1.3])  # in view of both cameras


@pytest.fixture(scope="module")
def world():
    cfg = ScenarioConfig()
    w = World(cfg, np.random.default_rng(0))
    w.reset(ball_position=BALL)
    return w


def _at(world, t: float) -> None:
    world.data.time = t  # the frame's exposure time; the ball stays where it was put


def test_faults_are_drawn_from_the_seed_alone():
    cfg = ScenarioConfig()
    for kind in FAULT_KINDS:
        assert draw_fault(kind, 7, cfg) == draw_fault(kind, 7, cfg)
    assert draw_fault("occlusion", 7).params != draw_fault("occlusion", 8).params
    for seed in range(20):
        t0, t1 = draw_fault("occlusion", seed).params["interval"]
        assert 0.05 - 1e-6 <= t1 - t0 <= 0.2 + 1e-6
        p = draw_fault("torque_limit", seed).params
        assert 1 <= p["joint"] <= 6 and 0.3 <= p["t"] <= 0.9 and p["factor"] == 0.7
    # the run-time draws too: two injectors of one fault give the same garbage
    fault = draw_fault("garbage_messages", 3)
    a, b = FaultInjector(fault, cfg), FaultInjector(fault, cfg)
    assert a.rng.random(5).tolist() == b.rng.random(5).tolist()


def test_occlusion_hides_the_ball_in_the_drawn_cameras_for_the_drawn_interval(world):
    cfg = world.cfg
    inner = IdealSource(world.cameras, cfg.ball.radius, 0.0, np.random.default_rng(1))
    source = OccludedSource(inner, [0.1, 0.2], [2], cfg.ball.radius)
    for seq, t in enumerate((0.05, 0.1, 0.15, 0.1999, 0.2, 0.3)):
        _at(world, t)
        frame = source.capture(world, seq)
        hidden = 0.1 <= t < 0.2
        assert frame.pixels[0] is not None
        assert (frame.pixels[1] is None) == hidden
    assert source.hidden == [1, 2, 3]
    # in images: a grey occluder over the ball, so the tracker finds nothing there
    imaging = SyntheticImageConfig(noise_std=0.0)
    synthetic = SyntheticSource(world.cameras, cfg.ball.radius, np.random.default_rng(2), imaging)
    both = OccludedSource(synthetic, [0.1, 0.2], [1, 2], cfg.ball.radius)
    tracker = StereoTracker(world.cameras, cfg.perception, cfg.ball.radius)
    _at(world, 0.0)
    assert isinstance(tracker.process(both.capture(world, 0), 0.01), BallMeasurement)
    _at(world, 0.15)
    rejected = tracker.process(both.capture(world, 1), 0.16)
    assert not isinstance(rejected, BallMeasurement) and rejected.reason.startswith("camera1")
    _at(world, 0.0)


def test_a_false_detection_is_a_ball_coloured_object_where_it_was_drawn(world):
    cfg = world.cfg
    fault = draw_fault("false_detections", 5, cfg)
    position = np.array(fault.params["position"])
    assert all(c.sees_ball(position, cfg.ball.radius)[0] for c in world.cameras)
    inner = IdealSource(world.cameras, cfg.ball.radius, 0.0, np.random.default_rng(1))
    source = DistractorSource(inner, position, [0.1, 0.2], 1.0, cfg.ball.radius, 0.0,
                              np.random.default_rng(3))  # fmt: skip
    tracker = StereoTracker(world.cameras, cfg.perception, cfg.ball.radius)
    _at(world, 0.15)
    m = tracker.process(source.capture(world, 0), 0.16)
    np.testing.assert_allclose(m.position, position, atol=1e-6)  # the tracker took it
    _at(world, 0.25)
    np.testing.assert_allclose(tracker.process(source.capture(world, 1), 0.26).position, BALL,
                               atol=1e-6)  # fmt: skip
    # in images: a disc of the ball's colour at its projection, in both cameras
    imaging = SyntheticImageConfig(noise_std=0.0)
    synthetic = SyntheticSource(world.cameras, cfg.ball.radius, np.random.default_rng(2), imaging)
    painted = DistractorSource(synthetic, position, [0.1, 0.2], 1.0, cfg.ball.radius, 0.0,
                               np.random.default_rng(3))  # fmt: skip
    _at(world, 0.15)
    frame = painted.capture(world, 2)
    for camera, image in zip(world.cameras, frame.images, strict=True):
        u, v = np.round(camera.project(position)[0]).astype(int)
        assert tuple(image[v, u]) == (217, 89, 20)
    _at(world, 0.0)


def test_frame_drops_drop_the_bursts_and_leave_the_clocks_own_draws_alone(cfg):
    plain = FrameClock.from_config(cfg, np.random.default_rng(4))
    inner = FrameClock.from_config(cfg, np.random.default_rng(4))
    clock = FaultyClock(inner, np.random.default_rng(5), probability=0.0, bursts=[[0.1, 0.15]])
    lost = [seq for seq in range(60) if clock.dropped()]
    expected = [s for s in range(60) if 0.1 <= s / cfg.cameras.rate_hz < 0.15]
    assert lost == expected == clock.lost and len(lost) >= 7
    assert clock.arrival_time(0.3) == plain.arrival_time(0.3)  # the same jitter stream
    random = FaultyClock(FrameClock.from_config(cfg, np.random.default_rng(4)),
                         np.random.default_rng(5), probability=0.3)  # fmt: skip
    share = np.mean([random.dropped() for _ in range(2000)])
    assert 0.25 < share < 0.35


def test_latency_spikes_delay_arrival_first_in_first_out(cfg):
    plain = FrameClock.from_config(cfg, np.random.default_rng(4))
    clock = FaultyClock(FrameClock.from_config(cfg, np.random.default_rng(4)),
                        np.random.default_rng(5), spikes=[[0.1, 0.12, 0.08]])  # fmt: skip
    times = np.arange(0, 0.3, 1 / cfg.cameras.rate_hz)
    arrivals = np.array([clock.arrival_time(t) for t in times])
    nominal = np.array([plain.arrival_time(t) for t in times])
    spiked = (times >= 0.1) & (times < 0.12)
    np.testing.assert_allclose(arrivals[spiked], nominal[spiked] + 0.08)
    assert (np.diff(arrivals) >= 0).all()  # a late one holds back the ones behind it
    assert (arrivals >= nominal).all() and (arrivals[times < 0.1] == nominal[times < 0.1]).all()
    assert (arrivals[times > 0.3 - 1e-9] == nominal[times > 0.3 - 1e-9]).all()


def _measurements(n: int) -> list[BallMeasurement]:
    return [BallMeasurement(seq=i, t_capture=i / 150, t_arrival=i / 150 + 0.01,
                            position=np.array([0.5, 2.0 - 0.02 * i, 1.3]), quality=0.75)
            for i in range(n)]  # fmt: skip


def test_garbage_on_the_link_is_skipped_by_the_decoder_and_the_measurements_get_through():
    garbage = GarbageLink(1.0, seed=6)  # garbage before every message
    decoder = MessageDecoder()
    sent = _measurements(300)
    got = []
    for m in sent:
        for data in (encode_heartbeat(m.t_capture), encode_measurement(m)):
            got += [x for x in decoder.feed(garbage(m.seq, m.t_capture, data))
                    if isinstance(x, BallMeasurement)]  # fmt: skip
    assert [m.seq for m in got] == [m.seq for m in sent]
    for a, b in zip(got, sent, strict=True):
        np.testing.assert_array_equal(a.position, b.position)
        assert a.t_capture == b.t_capture
    s = decoder.stats
    assert s.heartbeats == 300 and s.garbage_bytes > 0
    assert s.unknown_kind and s.unknown_version and s.non_finite and s.bad_length and s.bad_mac
    assert s.out_of_order and s.duplicate  # the replays
    # drawn from the seed and the frame: the same bytes again, in another process too
    again, copy = GarbageLink(1.0, seed=6), pickle.loads(pickle.dumps(GarbageLink(1.0, seed=6)))
    data = encode_measurement(sent[0])
    assert again(0, 0.0, data) == copy(0, 0.0, data) == GarbageLink(1.0, 6)(0, 0.0, data)
    quiet = GarbageLink(0.0, seed=6)
    assert quiet(1, 0.0, data) == data


def test_a_silent_link_sends_nothing_in_its_interval():
    silent = SilentLink(0.2, 0.4)
    assert silent(0, 0.1999, b"x") == b"x" and silent(1, 0.2, b"x") == b""
    assert silent(2, 0.3999, b"x") == b"" and silent(3, 0.4, b"x") == b"x"


def test_link_losses_are_drawn_in_flight_and_while_balancing_cut_or_silent(cfg):
    params = [draw_fault("link_loss", seed).params for seed in range(200)]
    for phase, (low, high) in (("flight", (0.05, 0.55)), ("balancing", (1.3, 2.2))):
        mine = [p for p in params if p["phase"] == phase]
        assert 70 < len(mine) < 130
        assert all(low <= p["at"] <= high for p in mine)
    for mode in ("cut", "silent"):
        assert 70 < sum(p["mode"] == mode for p in params) < 130
    for p in params:
        faults = FaultInjector(Fault(FaultKind.LINK_LOSS, p, 0), cfg).link_faults()
        if p["mode"] == "cut":
            assert "until" not in p and faults.cut_at == p["at"] and faults.corrupt is None
        else:
            assert 0.05 - 1e-6 <= p["until"] - p["at"] <= 0.3 + 1e-6
            assert faults.corrupt == SilentLink(p["at"], p["until"]) and faults.cut_at is None
    # only the link kinds act on the link
    for kind in FAULT_KINDS:
        injector = FaultInjector(draw_fault(kind, 1, cfg), cfg)
        assert (injector.link_faults() is None) == (kind not in ("link_loss", "garbage_messages"))


def test_a_calibration_error_moves_the_trackers_cameras_by_the_drawn_amount(cfg):
    rig = stereo_rig(cfg.cameras)
    fault = draw_fault("calibration_error", 11, cfg)
    believed = FaultInjector(fault, cfg).tracker_rig(rig)
    for true, wrong, error in zip(rig, believed, fault.params["cameras"], strict=True):
        shift = wrong.p_world_cam - true.p_world_cam
        np.testing.assert_allclose(shift, error["translation_m"], atol=1e-12)
        assert np.linalg.norm(shift) == pytest.approx(CALIBRATION_TRANSLATION)
        turn = true.R_world_cam.T @ wrong.R_world_cam
        angle = np.degrees(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1, 1)))
        assert angle == pytest.approx(CALIBRATION_ROTATION_DEG, abs=1e-6)
    # the other kinds leave the tracker's cameras as they are
    assert FaultInjector(draw_fault("occlusion", 11), cfg).tracker_rig(rig) is rig


def test_the_torque_limit_is_lowered_in_the_plant_at_the_drawn_time(cfg):
    world = World(cfg, np.random.default_rng(0))
    world.reset(q=world.robot.ready)
    fault = Fault(FaultKind.TORQUE_LIMIT, {"joint": 2, "t": 0.01, "factor": 0.7}, 0)
    injector = FaultInjector(fault, cfg)
    before = world.model.actuator_ctrlrange.copy()
    injector.before_step(0.005, world)
    np.testing.assert_array_equal(world.model.actuator_ctrlrange, before)
    injector.before_step(0.01, world)
    after = world.model.actuator_ctrlrange
    a = world._actuators[1]
    np.testing.assert_allclose(after[a], 0.7 * before[a])
    others = [i for i in range(len(before)) if i != a]
    np.testing.assert_array_equal(after[others], before[others])
    world.step(np.full(6, 1e4))  # far beyond every limit: MuJoCo clips to the lowered one
    assert world.data.actuator_force[a] == pytest.approx(0.7 * before[a, 1])
    assert injector.limited_at == 0.01
    injector.before_step(0.02, world)  # once only
    np.testing.assert_allclose(world.model.actuator_ctrlrange[a], 0.7 * before[a])
    # the controller's belief is not told
    np.testing.assert_array_equal(world.robot.torque_limits, before[world._actuators, 1])


def test_a_model_mismatch_changes_the_controllers_model_by_up_to_20_percent(cfg, robot):
    fault = draw_fault("model_mismatch", 0)
    belief = FaultInjector(fault, cfg).controller_config(cfg)
    assert belief.robot.mass_mismatch == belief.robot.inertia_mismatch == 0.2
    assert replace(belief, robot=cfg.robot) == cfg  # nothing else
    model = DynamicsModel.from_config(robot, belief, np.random.default_rng(0))
    scales = np.concatenate([model.mismatch.mass_scale, model.mismatch.inertia_scale])
    assert (np.abs(scales - 1) <= 0.2).all() and (np.abs(scales - 1) > 0.05).any()


def test_ft_noise_adds_its_bias_always_and_its_noise_in_bursts(cfg):
    fault = Fault(FaultKind.FT_NOISE, {"force_bias": [1.0, 0.0, 0.0], "torque_bias": [0, 0, 0.05],
                                       "bursts": [[0.5, 0.6, 5.0, 0.2]]})  # fmt: skip
    injector = FaultInjector(fault, cfg)

    def reading(t):
        return RobotSensors(t, np.zeros(6), np.zeros(6), np.zeros(3), np.zeros(3))

    quiet = injector.sense(reading(0.1))
    np.testing.assert_array_equal(quiet.force, [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(quiet.torque, [0.0, 0.0, 0.05])
    loud = np.array([injector.sense(reading(0.55)).force for _ in range(400)])
    assert np.std(loud, axis=0) == pytest.approx([5.0] * 3, rel=0.15)
    untouched = reading(0.55)
    assert FaultInjector(draw_fault("occlusion", 0), cfg).sense(untouched) is untouched


def test_every_kind_has_an_injector():
    cfg = ScenarioConfig()
    for kind in FAULT_KINDS:
        injector = FaultInjector(draw_fault(kind, 1, cfg), cfg)
        assert injector.fault_record()["kind"] == kind
