"""The tracker link in the episode's loop: measurements reach the controller through the wire.

`LinkHook` puts a link into an episode's loop (`ballcatch.sim.episode_hooks`). With
``link="tcp"`` (``ballcatch catch --link``) the tracker runs in its own process, gets every frame
pair over a pipe, and sends its results through the real TCP link of `ballcatch.perception.link`;
the controller gets only what the receiver decoded, at simulated time ``t_capture + max(nominal
latency, measured latency)``, and the link counts as lost when the receiver reports it or after
``silence_timeout`` simulated s without a valid message (then ``catcher.on_link_lost``).
``link="inproc"`` runs the same exchange (encoding, `LinkFaults`, a `MessageDecoder`) without
processes or sockets and with the nominal latency only, for reproducible campaigns. What is and
is not reproducible, and why: docs/link-protocol.md, "The link in the episode loop".
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ballcatch.config import PerceptionConfig
from ballcatch.perception.camera import StereoRig
from ballcatch.perception.link import (
    LinkStats,
    MeasurementReceiver,
    MeasurementSender,
    MessageDecoder,
    encode_heartbeat,
    encode_measurement,
)
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.perception.stereo import StereoFrame, StereoTracker
from ballcatch.sim.episode_hooks import EpisodeHook, TrackerPath
from ballcatch.sim.episode_result import EpisodeResult

if TYPE_CHECKING:
    from ballcatch.sim.episode import EpisodeLoop

__all__ = [
    "TRANSPORTS",
    "InProcessLink",
    "LinkFaults",
    "LinkHook",
    "LinkLoop",
    "TcpLink",
    "make_link",
]

TRANSPORTS = ("tcp", "inproc")


@dataclass(frozen=True)
class LinkFaults:
    """What a fault injector does to the link (applied on the tracker's side of the wire).

    Attributes:
        corrupt: called with (frame seq, t_capture s, the bytes the tracker would send for the
            frame); its return value is sent instead (``b""``: nothing). It must be picklable
            for the ``tcp`` transport (a module-level function or a dataclass instance).
        cut_at: the tracker closes its connection at the first frame exposed at or after this
            simulated time, s (and sends nothing more); None: never.
    """

    corrupt: Callable[[int, float, bytes], bytes] | None = None
    cut_at: float | None = None

    def is_cut(self, t_capture: float) -> bool:
        return self.cut_at is not None and t_capture >= self.cut_at - 1e-12

    def apply(self, seq: int, t_capture: float, data: bytes) -> bytes:
        return data if self.corrupt is None else bytes(self.corrupt(seq, t_capture, data))


def _ms(seconds: float) -> float:
    return round(seconds * 1e3, 3)


def frame_bytes(
    tracker: StereoTracker, frame: StereoFrame, t_nominal: float, token: str | None = None
) -> bytes:
    """What the tracker sends for one frame: its measurement, or a heartbeat (stamped with the
    frame's exposure time) for a frame without one, MAC'd with ``token``."""
    result = tracker.process(frame, t_nominal)
    if isinstance(result, BallMeasurement):
        return encode_measurement(result, token)
    return encode_heartbeat(frame.t_capture, token)


@dataclass
class _Transfer:
    """What one frame's exchange brought: the measurements stamped with the wall clock."""

    t_in: float  # wall clock (time.monotonic) when the tracker got the frame
    measurements: list[BallMeasurement]
    t_last_valid: float | None  # wall stamp of the last valid message, None if none
    lost: bool  # the tracker's side closed the link (a cut) or failed


class LinkLoop:
    """The simulated-time bookkeeping shared by the transports (see the module docstring).

    Args:
        silence_timeout: simulated s without a valid message after which the link is lost.
    """

    transport = "none"
    measured_latency = True  # False: the nominal latency only (reproducible in every run)

    def __init__(self, silence_timeout: float = 0.1) -> None:
        self.silence_timeout = silence_timeout
        self.frames = 0
        self.delivered = 0
        self.late = 0
        self.silent_frames = 0  # frames whose exchange brought no valid message
        self.latencies: list[float] = []  # measured, wall s, one per measurement
        self.last_valid = 0.0  # simulated arrival of the last valid message, s
        self.lost_at: float | None = None
        self._lost = False

    def exchange(self, frame: StereoFrame, t_nominal: float) -> list[BallMeasurement]:
        """Send one frame's result over the link; the measurements that came through, stamped
        with their simulated arrival times (they may be in the future of ``frame``)."""
        self.frames += 1
        transfer = self._transfer(frame, t_nominal)
        nominal_latency = t_nominal - frame.t_capture
        out = []
        for m in transfer.measurements:
            measured = self._measured(m.t_arrival, transfer.t_in)
            self.latencies.append(measured)
            late = measured > nominal_latency
            self.late += late
            arrival = m.t_capture + measured if late else t_nominal
            out.append(dataclasses.replace(m, t_arrival=arrival))
        self.delivered += len(out)
        if transfer.t_last_valid is None:
            self.silent_frames += 1
        else:
            measured = self._measured(transfer.t_last_valid, transfer.t_in)
            self.last_valid = max(self.last_valid, frame.t_capture + max(nominal_latency, measured))
        if transfer.lost:
            self._lost = True
        return out

    def _measured(self, t_wall: float, t_in: float) -> float:
        return max(0.0, t_wall - t_in) if self.measured_latency else 0.0

    def lost(self, t: float) -> bool:
        """Whether the link is lost at simulated time ``t`` (s); the first True is recorded."""
        if self.lost_at is None and (self._lost or t - self.last_valid > self.silence_timeout):
            self.lost_at = t
        return self.lost_at is not None

    def stats(self) -> LinkStats:
        raise NotImplementedError

    def summary(self) -> dict:
        """The link's part of ``result.json``."""
        s = self.stats()
        return {
            "transport": self.transport,
            "frames": self.frames,
            "messages": s.messages,
            "bytes": s.bytes_received,
            "garbage_bytes": s.garbage_bytes,
            "dropped": s.dropped,
            "measurements_delivered": self.delivered,
            "silent_frames": self.silent_frames,
            "late_measurements": self.late,
            "median_latency_ms": _ms(float(np.median(self.latencies)) if self.latencies else 0.0),
            "max_latency_ms": _ms(max(self.latencies, default=0.0)),
            "lost": self.lost_at is not None,
            "lost_at": self.lost_at,
            "stats": s.to_dict(),
        }

    def _transfer(self, frame: StereoFrame, t_nominal: float) -> _Transfer:
        raise NotImplementedError

    def close(self) -> None:
        pass


class InProcessLink(LinkLoop):
    """The exchange in this process: the tracker, the encoder, the faults and a
    `MessageDecoder` (no sockets); for fault campaigns of many episodes. Measurements arrive
    at their nominal times (no wall clock): an episode is reproducible in every run."""

    transport = "inproc"
    measured_latency = False

    def __init__(
        self,
        rig: StereoRig,
        perception: PerceptionConfig,
        radius: float,
        faults: LinkFaults | None = None,
        silence_timeout: float = 0.1,
    ) -> None:
        super().__init__(silence_timeout)
        self.tracker = StereoTracker(rig, perception, radius)
        self.faults = faults or LinkFaults()
        self.decoder = MessageDecoder()
        self._cut = False

    def _transfer(self, frame: StereoFrame, t_nominal: float) -> _Transfer:
        t_in = time.monotonic()
        data = frame_bytes(self.tracker, frame, t_nominal)
        data = self.faults.apply(frame.seq, frame.t_capture, data)
        if self._cut or self.faults.is_cut(frame.t_capture):
            if not self._cut:
                self.decoder.finish()
            self._cut = True
            return _Transfer(t_in, [], None, True)
        messages = self.decoder.feed(data)
        t_last = messages[-1].t_arrival if messages else None
        found = [m for m in messages if isinstance(m, BallMeasurement)]
        return _Transfer(t_in, found, t_last, False)

    def stats(self) -> LinkStats:
        return self.decoder.stats.copy()


def _tracker_main(conn, rig, perception, radius, port, token, faults) -> None:  # pragma: no cover
    """The tracker process: frames in over the pipe, bytes out over TCP; replies with
    (wall time it got the frame, bytes sent so far, whether the link is closed)."""
    tracker = StereoTracker(rig, perception, radius)
    sender = MeasurementSender("127.0.0.1", port, token=token)
    try:
        sender.connect(timeout=10.0)
    except OSError as error:
        conn.send(("error", str(error)))
        return
    conn.send(("ready", sender.bytes_sent))
    closed = False
    sent = sender.bytes_sent
    while True:
        try:
            item = conn.recv()
        except EOFError:  # the episode process went away
            break
        if item is None:
            break
        frame, t_nominal = item
        t_in = time.monotonic()
        data = frame_bytes(tracker, frame, t_nominal, token)
        data = faults.apply(frame.seq, frame.t_capture, data)
        if not closed and faults.is_cut(frame.t_capture):
            sender.close()
            closed = True
        if not closed and data:
            try:
                sender.send_raw(data)
                sent += len(data)
            except OSError:
                closed = True
        conn.send((t_in, sent, closed))
    sender.close()


class TcpLink(LinkLoop):
    """The tracker in a child process, joined to this one by the real TCP link.

    Args:
        rig, perception, radius: the tracker's cameras, settings and the ball radius.
        faults: what to do to the bytes on the tracker's side.
        silence_timeout: simulated s without a valid message after which the link is lost.
        wait_timeout: wall s to wait for a frame's exchange before calling the link lost.

    Raises:
        OSError: if the tracker process cannot start or connect.
    """

    transport = "tcp"

    def __init__(
        self,
        rig: StereoRig,
        perception: PerceptionConfig,
        radius: float,
        faults: LinkFaults | None = None,
        silence_timeout: float = 0.1,
        wait_timeout: float = 10.0,
    ) -> None:
        super().__init__(silence_timeout)
        self.wait_timeout = wait_timeout
        self.timeouts = 0
        token = secrets.token_hex(16)
        # liveness is judged in simulated time here: no wall-clock idle timeout
        self.receiver = MeasurementReceiver("127.0.0.1", 0, token=token, idle_timeout=math.inf)
        self.receiver.start()
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        port = self.receiver.port
        self.process = ctx.Process(
            target=_tracker_main,
            args=(child, rig, perception, radius, port, token, faults or LinkFaults()),
            name="ballcatch-tracker",
            daemon=True,
        )
        try:
            self.process.start()
            child.close()
            if not self._conn.poll(60.0):
                raise OSError("the tracker process did not start within 60 s")
            status, detail = self._conn.recv()
            if status != "ready":
                raise OSError(f"the tracker process could not connect: {detail}")
            if not self.receiver.wait_bytes(detail, self.wait_timeout):
                raise OSError("the tracker's hello did not arrive")
        except (OSError, EOFError) as error:
            self.close()
            raise OSError(str(error)) from None
        self._dead = False

    def _transfer(self, frame: StereoFrame, t_nominal: float) -> _Transfer:
        t0 = time.monotonic()
        rx = self.receiver
        if self._dead:
            return _Transfer(t0, [], None, True)
        before = rx.stats.messages
        try:
            self._conn.send((frame, t_nominal))
            if not self._conn.poll(self.wait_timeout):
                raise TimeoutError
            t_in, sent, closed = self._conn.recv()
        except (OSError, EOFError, TimeoutError):  # the tracker process hung or died
            self.timeouts += 1
            self._dead = True
            return _Transfer(t0, rx.poll(), None, True)
        if closed:
            rx.wait_connection_lost(self.wait_timeout)  # the loss is seen at this frame
        elif not rx.wait_bytes(sent, self.wait_timeout):
            self.timeouts += 1
        found = rx.poll()
        valid = rx.stats.messages > before
        t_last = rx.last_arrival if valid else None
        return _Transfer(t_in, found, t_last, closed or rx.connection_lost)

    def stats(self) -> LinkStats:
        return self.receiver.stats

    def summary(self) -> dict:
        out = super().summary()
        out["wait_timeouts"] = self.timeouts
        return out

    def close(self) -> None:
        """Stop the tracker process (joined, terminated if it does not end) and the receiver."""
        process = getattr(self, "process", None)
        if process is not None and process.pid is not None:
            try:
                self._conn.send(None)
            except (OSError, ValueError):
                pass
            process.join(5.0)
            if process.is_alive():
                process.terminate()
                process.join(5.0)
        self._conn.close()
        self.receiver.stop()


def make_link(
    transport: str,
    rig: StereoRig,
    perception: PerceptionConfig,
    radius: float,
    faults: LinkFaults | None = None,
) -> LinkLoop:
    """The link of ``transport`` (one of `TRANSPORTS`) for an episode."""
    if transport == "tcp":
        return TcpLink(rig, perception, radius, faults)
    if transport == "inproc":
        return InProcessLink(rig, perception, radius, faults)
    raise ValueError(f"link: must be one of {', '.join(TRANSPORTS)}, got {transport!r}")


class LinkHook(EpisodeHook):
    """The episode's measurements through a link of ``transport`` (one of `TRANSPORTS`) with
    ``faults`` on its bytes: the link replaces the in-process path (its tracker has that
    path's camera model, a calibration error's too); once the link is lost the catcher is told
    (``catcher.on_link_lost``); the result gets ``link``: the link's `summary` and
    ``controller_told_at``.

    Raises:
        ValueError: an unknown transport (from ``measurement_path``).
        OSError: with ``"tcp"``, if the tracker process cannot start or connect.
    """

    def __init__(self, transport: str, faults: LinkFaults | None = None) -> None:
        self.transport, self.faults = transport, faults
        self.wire: LinkLoop | None = None
        self._catcher = None
        self._reported = False

    def measurement_path(self, path: TrackerPath) -> LinkLoop:
        self.wire = make_link(self.transport, path.rig, path.perception, path.radius, self.faults)
        return self.wire

    def on_reset(self, episode: EpisodeLoop) -> None:
        self._catcher, self._reported = episode.catcher, False

    def before_control(self, t: float) -> None:
        if not self._reported and self.wire.lost(t):
            self._reported = True
            self._catcher.on_link_lost(t)

    def on_close(self) -> None:
        if self.wire is not None:
            self.wire.close()

    def record(self, result: EpisodeResult) -> EpisodeResult:
        link = self.wire.summary()
        link["controller_told_at"] = self._catcher.record.link_lost_at
        return dataclasses.replace(result, link=link)
