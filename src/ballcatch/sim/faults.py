"""Fault injection for one episode.

A `Fault` is one kind of fault (`FaultKind`) with its parameters, drawn from the episode's seed
(`draw_fault`): the same seed gives the same fault, whatever the number of workers. `run_episode`
(``faults=``) builds a `FaultInjector` from it, an `EpisodeHook` that wraps the parts of the
loop the fault touches, each on one side of the wall: on the plant side the image source
(``occlusion``, ``false_detections``), the frame clock (``frame_drops``, ``latency_spikes``),
the F/T reading (``ft_noise``) and the plant's torque limit (``torque_limit``); on the wire the
tracker link's bytes (``link_loss``, ``garbage_messages``, through `ballcatch.sim.link_loop`);
on the controller side what it believes (``calibration_error``: the tracker's camera model;
``model_mismatch``: the controller's dynamics model). The injector's randomness is its own
stream, so a faulted episode differs from the fault-free one of the same seed by the fault
alone. Every kind with its parameters: docs/reliability.md, "The faults".
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from ballcatch.config import ScenarioConfig, replace
from ballcatch.perception.camera import PinholeCamera, StereoRig, stereo_rig
from ballcatch.perception.link import (
    HEADER,
    KIND_MEASUREMENT,
    MAGIC,
    PROTOCOL_VERSION,
    encode_measurement,
    frame_message,
)
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.perception.stereo import StereoFrame
from ballcatch.robot.kinematics import Array
from ballcatch.sensors import RobotSensors
from ballcatch.sim.episode_hooks import EpisodeHook
from ballcatch.sim.episode_result import EpisodeResult
from ballcatch.sim.link_loop import LinkFaults


class FaultKind(StrEnum):
    """The faults a campaign injects (`ballcatch.sim.faults` module docstring)."""

    NONE = "none"
    OCCLUSION = "occlusion"
    FRAME_DROPS = "frame_drops"
    FALSE_DETECTIONS = "false_detections"
    LATENCY_SPIKES = "latency_spikes"
    LINK_LOSS = "link_loss"
    GARBAGE_MESSAGES = "garbage_messages"
    FT_NOISE = "ft_noise"
    CALIBRATION_ERROR = "calibration_error"
    MODEL_MISMATCH = "model_mismatch"
    TORQUE_LIMIT = "torque_limit"


FAULT_KINDS = tuple(k.value for k in FaultKind)

#: Parameter ranges of the drawn faults (times in s since release, unless said otherwise).
OCCLUSION_DURATION = (0.05, 0.2)  # s
OCCLUSION_START = (0.0, 0.6)
DROP_PROBABILITY = (0.02, 0.1)  # per frame pair, besides the bursts
DROP_BURSTS = (1, 3)
DROP_BURST_DURATION = (0.03, 0.15)  # s
BURST_START = (0.0, 0.8)
LATENCY_SPIKES = (1, 3)
LATENCY_SPIKE_DURATION = (0.02, 0.1)  # s of exposures delayed
LATENCY_SPIKE_EXTRA = (0.03, 0.15)  # s of extra latency
#: when a link loss begins: in the ball's flight (before the catching contact of every
#: ``paper`` throw: they reach the catch region 0.6-0.9 s after release) or while balancing
#: (after it: the latest catching contact seen in 22 ``paper`` episodes was at 1.17 s; the
#: record's ``lost_before_catch`` says per episode); each phase with probability 1/2
LINK_LOSS_FLIGHT = (0.05, 0.55)
LINK_LOSS_BALANCING = (1.3, 2.2)
LINK_LOSS_MODES = ("cut", "silent")  # each with probability 1/2
LINK_LOSS_DURATION = (0.05, 0.3)  # s, of a silent loss (seen as lost after 0.1 s)
GARBAGE_PROBABILITY = (0.2, 0.8)  # per measurement, of garbage before it
DISTRACTOR_START = (0.0, 0.5)
DISTRACTOR_DURATION = (0.1, 0.5)  # s
DISTRACTOR_CONFUSION = (0.2, 0.6)  # projected source: share of frames the tracker takes it
#: where a distractor is (m): in front of the robot, where throws fly
DISTRACTOR_LOW, DISTRACTOR_HIGH = (0.1, 0.0, 0.4), (0.9, 2.5, 1.8)
FT_FORCE_BIAS = (0.5, 2.0)  # N, magnitude (random direction)
FT_TORQUE_BIAS = (0.02, 0.1)  # N m
FT_BURSTS = (1, 3)
FT_BURST_DURATION = (0.02, 0.1)  # s
FT_BURST_START = (0.4, 1.5)
FT_BURST_FORCE_STD = (2.0, 10.0)  # N
FT_BURST_TORQUE_STD = (0.1, 0.5)  # N m
CALIBRATION_TRANSLATION = 0.002  # m, each camera
CALIBRATION_ROTATION_DEG = 0.2  # each camera
MODEL_MISMATCH = 0.2  # half-width of the relative mass and inertia errors
TORQUE_LIMIT_FACTOR = 0.7  # the lowered limit, of the nominal
TORQUE_LIMIT_TIME = (0.3, 0.9)  # s: between the first plans and the catching contacts

#: Occluder colour (a grey object in front of the ball), RGB.
_OCCLUDER_RGB = (110, 110, 110)
#: The ball's colour in the images (MuJoCo's albedo 0.85, 0.35, 0.08, lit), RGB.
_BALL_RGB = (217, 89, 20)


@dataclass(frozen=True)
class Fault:
    """One fault of an episode: its kind, its drawn parameters (JSON-ready) and the seed of its
    run-time randomness."""

    kind: FaultKind
    params: dict = field(default_factory=dict)
    seed: int = 0

    def to_dict(self) -> dict:
        return {"kind": self.kind.value, "params": self.params, "seed": self.seed}


def _fault_rng(seed: int, kind: FaultKind, purpose: int) -> np.random.Generator:
    """A generator of the episode seed, the kind (by its name: stable if kinds are added) and
    the purpose (0: the parameters, 1: run-time draws)."""
    return np.random.default_rng(
        np.random.SeedSequence([seed, zlib.crc32(kind.value.encode()), purpose])
    )


def _intervals(rng, count: tuple[int, int], start: tuple, duration: tuple) -> list[list[float]]:
    n = int(rng.integers(count[0], count[1] + 1))
    out = []
    for _ in range(n):
        t0 = float(rng.uniform(*start))
        out.append([round(t0, 6), round(t0 + float(rng.uniform(*duration)), 6)])
    return sorted(out)


def _unit(rng) -> list[float]:
    v = rng.normal(size=3)
    return (v / np.linalg.norm(v)).tolist()


def draw_fault(kind: FaultKind | str, seed: int, cfg: ScenarioConfig | None = None) -> Fault:
    """The fault of ``kind`` of the episode with ``seed``: its parameters drawn from the seed
    (the ranges are this module's constants); ``cfg`` places the distractors in the cameras'
    view (default: the built-in scenario)."""
    kind = FaultKind(kind)
    rng = _fault_rng(seed, kind, 0)
    p: dict = {}
    if kind is FaultKind.OCCLUSION:
        t0 = float(rng.uniform(*OCCLUSION_START))
        p["interval"] = [round(t0, 6), round(t0 + float(rng.uniform(*OCCLUSION_DURATION)), 6)]
        p["cameras"] = [[1], [2], [1, 2]][int(rng.integers(3))]
    elif kind is FaultKind.FRAME_DROPS:
        p["probability"] = round(float(rng.uniform(*DROP_PROBABILITY)), 6)
        p["bursts"] = _intervals(rng, DROP_BURSTS, BURST_START, DROP_BURST_DURATION)
    elif kind is FaultKind.FALSE_DETECTIONS:
        rig = stereo_rig((cfg or ScenarioConfig()).cameras)
        radius = (cfg or ScenarioConfig()).ball.radius
        for _ in range(100):  # a place both cameras see
            position = rng.uniform(DISTRACTOR_LOW, DISTRACTOR_HIGH)
            if all(c.sees_ball(position, radius)[0] for c in rig):
                break
        t0 = float(rng.uniform(*DISTRACTOR_START))
        p["position"] = [round(float(x), 6) for x in position]
        p["interval"] = [round(t0, 6), round(t0 + float(rng.uniform(*DISTRACTOR_DURATION)), 6)]
        p["confusion"] = round(float(rng.uniform(*DISTRACTOR_CONFUSION)), 6)
    elif kind is FaultKind.LATENCY_SPIKES:
        p["spikes"] = [
            [*interval, round(float(rng.uniform(*LATENCY_SPIKE_EXTRA)), 6)]
            for interval in _intervals(rng, LATENCY_SPIKES, BURST_START, LATENCY_SPIKE_DURATION)
        ]
    elif kind is FaultKind.LINK_LOSS:
        p["phase"] = ("flight", "balancing")[int(rng.integers(2))]
        p["mode"] = LINK_LOSS_MODES[int(rng.integers(2))]
        start = LINK_LOSS_FLIGHT if p["phase"] == "flight" else LINK_LOSS_BALANCING
        t0 = float(rng.uniform(*start))
        p["at"] = round(t0, 6)
        if p["mode"] == "silent":
            p["until"] = round(t0 + float(rng.uniform(*LINK_LOSS_DURATION)), 6)
    elif kind is FaultKind.GARBAGE_MESSAGES:
        p["probability"] = round(float(rng.uniform(*GARBAGE_PROBABILITY)), 6)
    elif kind is FaultKind.FT_NOISE:
        for name, size in (("force_bias", FT_FORCE_BIAS), ("torque_bias", FT_TORQUE_BIAS)):
            p[name] = (float(rng.uniform(*size)) * np.array(_unit(rng))).round(6).tolist()
        p["bursts"] = [
            [*interval, round(float(rng.uniform(*FT_BURST_FORCE_STD)), 6),
             round(float(rng.uniform(*FT_BURST_TORQUE_STD)), 6)]
            for interval in _intervals(rng, FT_BURSTS, FT_BURST_START, FT_BURST_DURATION)
        ]  # fmt: skip
    elif kind is FaultKind.CALIBRATION_ERROR:
        p["cameras"] = [
            {"translation_m": (CALIBRATION_TRANSLATION * np.array(_unit(rng))).tolist(),
             "rotation_axis": _unit(rng), "rotation_deg": CALIBRATION_ROTATION_DEG}
            for _ in range(2)
        ]  # fmt: skip
    elif kind is FaultKind.MODEL_MISMATCH:
        p["mass_mismatch"] = p["inertia_mismatch"] = MODEL_MISMATCH
    elif kind is FaultKind.TORQUE_LIMIT:
        p["joint"] = int(rng.integers(1, 7))
        p["t"] = round(float(rng.uniform(*TORQUE_LIMIT_TIME)), 6)
        p["factor"] = TORQUE_LIMIT_FACTOR
    return Fault(kind, p, int(seed))


def _inside(t: float, intervals: Sequence[Sequence[float]]) -> Sequence[float] | None:
    """The first interval [t0, t1) that holds t, or None."""
    for interval in intervals:
        if interval[0] <= t < interval[1]:
            return interval
    return None


# ---- controller side: beliefs ---------------------------------------------------------------
def _rotation(axis: Sequence[float], angle_deg: float) -> Array:
    import cv2

    rvec = np.asarray(axis, dtype=float) * math.radians(angle_deg)
    return cv2.Rodrigues(rvec)[0]


def miscalibrated(rig: StereoRig, cameras: Sequence[dict]) -> StereoRig:
    """``rig`` with each camera's pose moved (``translation_m``, m, world frame) and turned
    (``rotation_deg`` about ``rotation_axis``, world frame): what a slightly wrong extrinsic
    calibration believes."""
    moved = []
    for camera, error in zip(rig, cameras, strict=True):
        R = _rotation(error["rotation_axis"], error["rotation_deg"])
        moved.append(
            dataclasses.replace(
                camera,
                R_world_cam=R @ camera.R_world_cam,
                p_world_cam=camera.p_world_cam + np.asarray(error["translation_m"], float),
            )
        )
    return StereoRig(moved[0], moved[1], rig.registered)


# ---- plant side: cameras, clock, sensors ------------------------------------------------------
def _image_radius(camera: PinholeCamera, p_world: Array, radius: float) -> tuple[Array, float]:
    """Pixel centre (2,) and apparent radius (px) of a ball of ``radius`` at ``p_world``."""
    depth = float(camera.to_camera(p_world)[2])
    return camera.project(p_world)[0], camera.focal_length_px * radius / max(depth, 1e-3)


class OccludedSource:
    """Plant side: an image source whose ball is hidden in ``cameras`` (1, 2) during
    ``interval`` (s): no pixel (``projected``), or a grey occluder over it in the image."""

    def __init__(self, inner, interval: Sequence[float], cameras: Sequence[int], radius: float):
        self.inner, self.interval, self.cameras, self.radius = inner, interval, cameras, radius
        self.name = inner.name
        self.hidden: list[int] = []  # the frames it hid the ball in

    def capture(self, world, seq: int) -> StereoFrame:
        frame = self.inner.capture(world, seq)
        if _inside(frame.t_capture, [self.interval]) is None:
            return frame
        self.hidden.append(seq)
        if frame.pixels is not None:
            pixels = [None if i in self.cameras else u for i, u in enumerate(frame.pixels, 1)]
            return dataclasses.replace(frame, pixels=(pixels[0], pixels[1]))
        import cv2

        ball = world.truth_ball()
        images = list(frame.images)
        for i, camera in enumerate(world.cameras, start=1):
            if i not in self.cameras:
                continue
            centre, r = _image_radius(camera, ball.position, self.radius)
            # the blur of one exposure (1/rate) at most, and a margin
            half = math.ceil(1.6 * r + 2.0)
            x, y = (round(float(c)) for c in centre)
            image = images[i - 1].copy()
            cv2.rectangle(image, (x - half, y - half), (x + half, y + half), _OCCLUDER_RGB, -1)
            images[i - 1] = image
        return dataclasses.replace(frame, images=(images[0], images[1]))

    def close(self) -> None:
        if hasattr(self.inner, "close"):
            self.inner.close()


class DistractorSource:
    """Plant side: a ball-coloured object at ``position`` (m) in view during ``interval``:
    painted into both images as a disc of the ball's colour and image size; for pixel frames
    (``projected``), the tracker reports its pixels instead of the ball's in a ``confusion`` share
    of the frames."""

    def __init__(self, inner, position, interval, confusion, radius, pixel_noise, rng):
        self.inner, self.position = inner, np.asarray(position, dtype=float)
        self.interval, self.confusion, self.radius = interval, confusion, radius
        self.pixel_noise, self.rng = pixel_noise, rng
        self.name = inner.name
        self.confused: list[int] = []  # frames whose pixels are the distractor's

    def capture(self, world, seq: int) -> StereoFrame:
        frame = self.inner.capture(world, seq)
        if _inside(frame.t_capture, [self.interval]) is None:
            return frame
        if frame.pixels is not None:
            if self.rng.random() >= self.confusion:
                return frame
            self.confused.append(seq)
            pixels = [
                c.project(self.position)[0] + self.rng.normal(0.0, self.pixel_noise, 2)
                for c in world.cameras
            ]
            return dataclasses.replace(frame, pixels=(pixels[0], pixels[1]))
        import cv2

        self.confused.append(seq)
        images = []
        for camera, image in zip(world.cameras, frame.images, strict=True):
            centre, r = _image_radius(camera, self.position, self.radius)
            image = image.copy()
            x, y = (round(float(c)) for c in centre)
            cv2.circle(image, (x, y), max(1, round(r)), _BALL_RGB, -1, cv2.LINE_AA)
            images.append(image)
        return dataclasses.replace(frame, images=(images[0], images[1]))

    def close(self) -> None:
        if hasattr(self.inner, "close"):
            self.inner.close()


class FaultyClock:
    """Plant side: a `FrameClock` that also loses frames (with ``probability`` each and all in
    the ``bursts`` intervals) and delays the measurements of frames exposed in a ``spikes``
    interval (t0, t1, extra s); arrivals stay first in, first out. The inner clock is asked
    first every time, so its own draws are those of the fault-free episode."""

    def __init__(self, inner, rng, probability=0.0, bursts=(), spikes=()):
        self.inner, self.rng = inner, rng
        self.probability, self.bursts, self.spikes = probability, bursts, spikes
        self._frames = 0  # frames asked about by `dropped` (one call per frame, in order)
        self._last_arrival = -math.inf
        self.lost: list[int] = []
        self.delayed: list[float] = []  # capture times of the delayed frames

    def frame_time(self, seq: int) -> float:
        return self.inner.frame_time(seq)

    def dropped(self) -> bool:
        seq, self._frames = self._frames, self._frames + 1
        lost = self.inner.dropped()
        t = self.inner.frame_time(seq)
        if self.probability > 0.0 and self.rng.random() < self.probability:
            lost = True
        if _inside(t, self.bursts) is not None:
            lost = True
        if lost:
            self.lost.append(seq)
        return lost

    def arrival_time(self, t_capture: float) -> float:
        t = self.inner.arrival_time(t_capture)
        spike = _inside(t_capture, self.spikes)
        if spike is not None:
            t += spike[2]
            self.delayed.append(t_capture)
        if self.spikes:
            t = max(t, self._last_arrival)  # a late message holds back the ones behind it
            self._last_arrival = t
        return t


# ---- the wire: what LinkFaults.corrupt does to a frame's bytes (picklable, for "tcp" too) ----
@dataclass(frozen=True)
class SilentLink:
    """`LinkFaults.corrupt` of a silent link loss: nothing is sent for the frames exposed in
    [t0, t1) s (a tracker or network that stalls without closing the connection)."""

    t0: float
    t1: float

    def __call__(self, seq: int, t_capture: float, data: bytes) -> bytes:
        return b"" if self.t0 <= t_capture < self.t1 else data


#: The kinds of garbage `GarbageLink` sends (one per garbage item, uniformly).
GARBAGE_KINDS = (
    "random_bytes",  # without the magic
    "unknown_kind",  # a framed message of a kind the decoder does not know
    "future_version",  # a header of the next protocol version
    "non_finite",  # a measurement with a NaN position, its MAC right
    "bad_length",  # a measurement header announcing the wrong length
    "forged",  # a measurement under another token (its MAC wrong)
    "cut_copy",  # the frame's own message cut short
    "replay",  # an earlier measurement again (out of order or a duplicate)
)


@dataclass
class GarbageLink:
    """`LinkFaults.corrupt` of ``garbage_messages``: before a frame's message, with
    ``probability``, one item of garbage (`GARBAGE_KINDS`, drawn from ``seed`` and the frame's
    seq). The items that are framed messages are MAC'd with the default token (that of
    ``link="inproc"``); over ``tcp`` (a random token) they are all ``bad_mac``. Keeps the last
    measurement messages it passed, for replays (a copy per process: picklable)."""

    probability: float
    seed: int
    sent: list = field(default_factory=list)

    def __call__(self, seq: int, t_capture: float, data: bytes) -> bytes:
        rng = np.random.default_rng([self.seed, seq])
        out = self.garbage(rng, data) if rng.random() < self.probability else b""
        if data[5:6] == bytes([KIND_MEASUREMENT]):
            self.sent = [*self.sent[-31:], data]
        return out + data

    def garbage(self, rng: np.random.Generator, data: bytes) -> bytes:
        """One item of garbage to put before ``data`` (a frame's message)."""
        kind = GARBAGE_KINDS[int(rng.integers(len(GARBAGE_KINDS)))]
        if kind == "replay" and not self.sent:
            kind = "random_bytes"
        if kind == "random_bytes":
            junk = rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8).tobytes()
            while MAGIC in junk:
                junk = junk.replace(MAGIC, b"")
            return junk
        if kind == "unknown_kind":
            return frame_message(200, bytes(int(rng.integers(0, 32))))
        if kind == "future_version":
            return HEADER.pack(MAGIC, PROTOCOL_VERSION + 1, KIND_MEASUREMENT, 40) + bytes(48)
        if kind == "non_finite":
            import struct

            payload = struct.pack("<Iddddf", 2**31, 0.0, math.nan, 0.0, 0.0, 1.0)
            return frame_message(KIND_MEASUREMENT, payload)
        if kind == "bad_length":
            return HEADER.pack(MAGIC, PROTOCOL_VERSION, KIND_MEASUREMENT, 12) + bytes(20)
        if kind == "forged":
            m = BallMeasurement(2**31, 0.0, 0.0, np.zeros(3), 1.0)
            return encode_measurement(m, token="not the token")
        if kind == "cut_copy":
            return data[: int(rng.integers(1, len(data)))]
        return self.sent[int(rng.integers(len(self.sent)))]  # a replay


# ---- the injector -----------------------------------------------------------------------------
class FaultInjector(EpisodeHook):
    """The episode hooks of one `Fault` (module docstring); each is the identity for the kinds
    it does not concern. The result gets ``fault``: `fault_record`."""

    def __init__(self, fault: Fault, cfg: ScenarioConfig):
        self.fault, self.cfg = fault, cfg
        self.kind, self.p = fault.kind, fault.params
        self.rng = _fault_rng(fault.seed, fault.kind, 1)
        self.source = None
        self.clock = None
        self.limited_at: float | None = None  # when the torque limit was lowered
        self.noisy_readings = 0  # F/T readings in a noise burst
        self._limit_done = False
        self._dynamics = None  # the controller's model, once the episode is built

    # controller side
    def controller_config(self, cfg: ScenarioConfig) -> ScenarioConfig:
        """The scenario the controller's dynamics model is made from (its belief)."""
        if self.kind is not FaultKind.MODEL_MISMATCH:
            return cfg
        robot = replace(
            cfg.robot,
            mass_mismatch=self.p["mass_mismatch"],
            inertia_mismatch=self.p["inertia_mismatch"],
        )
        return replace(cfg, robot=robot)

    def tracker_rig(self, rig: StereoRig) -> StereoRig:
        """The camera model the tracker triangulates with (its belief of the plant's rig)."""
        if self.kind is not FaultKind.CALIBRATION_ERROR:
            return rig
        return miscalibrated(rig, self.p["cameras"])

    # plant side
    def wrap_source(self, source):
        if self.kind is FaultKind.OCCLUSION:
            source = OccludedSource(
                source, self.p["interval"], self.p["cameras"], self.cfg.ball.radius
            )
        elif self.kind is FaultKind.FALSE_DETECTIONS:
            source = DistractorSource(
                source, self.p["position"], self.p["interval"], self.p["confusion"],
                self.cfg.ball.radius, self.cfg.cameras.pixel_noise, self.rng,
            )  # fmt: skip
        self.source = source
        return source

    def wrap_clock(self, clock):
        if self.kind is FaultKind.FRAME_DROPS:
            clock = FaultyClock(clock, self.rng, self.p["probability"], self.p["bursts"])
        elif self.kind is FaultKind.LATENCY_SPIKES:
            clock = FaultyClock(clock, self.rng, spikes=self.p["spikes"])
        self.clock = clock
        return clock

    def sense(self, sensors: RobotSensors) -> RobotSensors:
        """The F/T reading with the fault's bias and noise bursts (``ft_noise``)."""
        if self.kind is not FaultKind.FT_NOISE:
            return sensors
        force = sensors.force + np.asarray(self.p["force_bias"])
        torque = sensors.torque + np.asarray(self.p["torque_bias"])
        burst = _inside(sensors.t, self.p["bursts"])
        if burst is not None:
            self.noisy_readings += 1
            force = force + self.rng.normal(0.0, burst[2], 3)
            torque = torque + self.rng.normal(0.0, burst[3], 3)
        return dataclasses.replace(sensors, force=force, torque=torque)

    def before_step(self, t: float, world) -> None:
        """Before each plant step at time ``t``: the torque limit falls."""
        if self.kind is FaultKind.TORQUE_LIMIT and not self._limit_done and t >= self.p["t"]:
            lower_torque_limit(world, self.p["joint"], self.p["factor"])
            self.limited_at, self._limit_done = t, True

    # the wire
    def link_faults(self) -> LinkFaults | None:
        """What the fault does to the tracker link (``link_loss``, ``garbage_messages``), for
        `run_episode`'s link (``inproc`` unless asked otherwise); None for the other kinds."""
        p = self.p
        if self.kind is FaultKind.LINK_LOSS:
            if p["mode"] == "cut":
                return LinkFaults(cut_at=p["at"])
            return LinkFaults(corrupt=SilentLink(p["at"], p["until"]))
        if self.kind is FaultKind.GARBAGE_MESSAGES:
            seed = int(self.rng.integers(2**63))
            return LinkFaults(corrupt=GarbageLink(p["probability"], seed))
        return None

    def on_reset(self, episode) -> None:
        self._dynamics = episode.dynamics

    def record(self, result: EpisodeResult) -> EpisodeResult:
        return dataclasses.replace(
            result, fault=self.fault_record(self._dynamics, result.link, result.t_c)
        )

    def fault_record(
        self, dynamics=None, link: dict | None = None, t_c: float | None = None
    ) -> dict:
        """The fault and what it did, for the episode's result (``fault``); ``dynamics``: the
        controller's model (its drawn scales are recorded for ``model_mismatch``); ``link``:
        the episode's link counters (`LinkHook`'s) and ``t_c`` its catching contact's time, s,
        for the link kinds."""
        done: dict = {}
        if self.kind is FaultKind.MODEL_MISMATCH and dynamics is not None:
            done["mass_scale"] = dynamics.mismatch.mass_scale.round(6).tolist()
            done["inertia_scale"] = dynamics.mismatch.inertia_scale.round(6).tolist()
        if isinstance(self.source, OccludedSource):
            done["frames_hidden"] = len(self.source.hidden)
        if isinstance(self.source, DistractorSource):
            done["frames_with_distractor"] = len(self.source.confused)
        if isinstance(self.clock, FaultyClock):
            done["frames_lost"] = len(self.clock.lost)
            done["frames_delayed"] = len(self.clock.delayed)
        if link is not None and self.kind in (FaultKind.LINK_LOSS, FaultKind.GARBAGE_MESSAGES):
            s = link["stats"]
            done.update(
                transport=link["transport"], frames=link["frames"],
                silent_frames=link["silent_frames"], decoded=s["measurements"],
                garbage_bytes=s["garbage_bytes"], dropped_messages=s["dropped"],
                link_lost_at=link["controller_told_at"],
            )  # fmt: skip
            if self.kind is FaultKind.LINK_LOSS:
                lost = link["controller_told_at"]
                # when the controller learnt of it, against the catching contact it planned
                done["lost_before_catch"] = (
                    None if lost is None else bool(t_c is None or lost < t_c)
                )
        if self.kind is FaultKind.TORQUE_LIMIT:
            done["lowered_at"] = self.limited_at
        if self.kind is FaultKind.FT_NOISE:
            done["noisy_readings"] = self.noisy_readings
        return {**self.fault.to_dict(), "applied": done}


def lower_torque_limit(world, joint: int, factor: float) -> None:
    """Plant side: joint ``joint``'s (1-based) actuator range in the MuJoCo model times ``factor``
    (MuJoCo clips the commanded torque to it from the next step)."""
    a = world._actuators[joint - 1]
    world.model.actuator_ctrlrange[a] *= factor
    world.torque_limits = world.model.actuator_ctrlrange[world._actuators].copy()
