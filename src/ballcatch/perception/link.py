"""TCP link from the tracker process to the controller: a small versioned binary protocol.

The vision side (`MeasurementSender`) streams `BallMeasurement`s, heartbeats and "ball lost"
notices; the controller side (`MeasurementReceiver`) accepts the connection in a background
thread, validates every message with a `MessageDecoder` and queues the valid measurements.
Bad input is dropped and counted in `LinkStats`, never raised. The byte layout and the rules
are documented in ``docs/link-protocol.md``.

Wire format (little-endian, `struct`): an 8-byte header ``magic b"BCAT", version u8, kind u8,
payload_length u16``, the payload of the kind, and an 8-byte MAC (HMAC-SHA256 of header and
payload keyed by `token_digest` of the shared token, truncated):

* ``KIND_MEASUREMENT`` (1): ``seq u32, t_capture f64, x f64, y f64, z f64, quality f32`` (40 B),
* ``KIND_HEARTBEAT`` (2): ``t_sent f64`` (8 B),
* ``KIND_BALL_LOST`` (3): ``seq u32, t_capture f64`` (12 B),
* ``KIND_HELLO`` (4): ``token_digest 32 B`` (SHA-256 of the shared token, `token_digest`): the
  first message of every connection; the receiver admits a connection only after a valid one.

``t_arrival`` is not sent: the receiver stamps it with its own clock.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import hmac
import math
import os
import selectors
import socket
import struct
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import TYPE_CHECKING, Self, TypeVar

import numpy as np

from ballcatch.perception.measurement import BallMeasurement

if TYPE_CHECKING:
    from ballcatch.config import PerceptionConfig

__all__ = [
    "DEFAULT_TOKEN",
    "HEADER",
    "KIND_BALL_LOST",
    "KIND_HEARTBEAT",
    "KIND_HELLO",
    "KIND_MEASUREMENT",
    "MAC_SIZE",
    "MAGIC",
    "MAX_PAYLOAD_LENGTH",
    "PROTOCOL_VERSION",
    "TOKEN_ENV",
    "BallLost",
    "Heartbeat",
    "Hello",
    "LinkStats",
    "MeasurementReceiver",
    "MeasurementSender",
    "Message",
    "MessageDecoder",
    "default_token",
    "encode_ball_lost",
    "encode_heartbeat",
    "encode_hello",
    "encode_measurement",
    "frame_message",
    "token_digest",
]

MAGIC = b"BCAT"
PROTOCOL_VERSION = 2  # 2: every message carries a MAC; a hello opens the connection
KIND_MEASUREMENT = 1
KIND_HEARTBEAT = 2
KIND_BALL_LOST = 3
KIND_HELLO = 4
MAX_PAYLOAD_LENGTH = 256  # bytes; a header announcing more is "oversized"
MAC_SIZE = 8  # bytes: HMAC-SHA256 of header + payload, truncated

HEADER = struct.Struct("<4sBBH")  # magic, version, kind, payload_length
_MEASUREMENT = struct.Struct("<Iddddf")  # seq, t_capture, x, y, z, quality
_HEARTBEAT = struct.Struct("<d")  # t_sent
_BALL_LOST = struct.Struct("<Id")  # seq, t_capture
_HELLO_SIZE = 32  # bytes: a SHA-256 digest
_PAYLOAD_LENGTH = {
    KIND_MEASUREMENT: _MEASUREMENT.size,
    KIND_HEARTBEAT: _HEARTBEAT.size,
    KIND_BALL_LOST: _BALL_LOST.size,
    KIND_HELLO: _HELLO_SIZE,
}
#: The token both ends use when none is given and ``$BALLCATCH_LINK_TOKEN`` is not set: enough
#: to turn away stray local clients (port scanners, a wrong program), not a secret.
DEFAULT_TOKEN = "ballcatch-local"
TOKEN_ENV = "BALLCATCH_LINK_TOKEN"
_MAX_SEQ = 2**32 - 1
_RECV_CHUNK = 65536  # bytes read per recv() call
_T = TypeVar("_T")


@dataclass(frozen=True)
class Heartbeat:
    """A keep-alive from the tracker.

    Attributes:
        t_sent: the sender's clock when it sent the heartbeat, s (informational).
        t_arrival: the receiver's clock (plus its offset) when it arrived, s.
    """

    t_sent: float
    t_arrival: float


@dataclass(frozen=True)
class BallLost:
    """The tracker's notice that it lost the ball.

    Attributes:
        seq: frame number at which the ball was lost (same sequence as the measurements).
        t_capture: exposure time of that frame, s (the camera clock).
        t_arrival: the receiver's clock (plus its offset) when the notice arrived, s.
    """

    seq: int
    t_capture: float
    t_arrival: float


@dataclass(frozen=True)
class Hello:
    """The first message of a connection: the tracker's proof that it knows the token.

    Attributes:
        digest: `token_digest` of the sender's token (32 bytes).
        t_arrival: the receiver's clock (plus its offset) when it arrived, s.
    """

    digest: bytes
    t_arrival: float


Message = BallMeasurement | Heartbeat | BallLost | Hello


def default_token() -> str:
    """``$BALLCATCH_LINK_TOKEN`` if set (and not empty), else `DEFAULT_TOKEN`."""
    return os.environ.get(TOKEN_ENV) or DEFAULT_TOKEN


def token_digest(token: str) -> bytes:
    """What a hello carries for ``token``: SHA-256 of ``b"ballcatch-link-v1:" + token``."""
    return hashlib.sha256(b"ballcatch-link-v1:" + token.encode("utf-8")).digest()


@dataclass
class LinkStats:
    """Counters of one decoder or receiver; all counts, ``bytes_received`` in bytes.

    Valid messages: ``measurements``, ``heartbeats``, ``ball_lost``.
    Skipped bytes: ``bad_magic`` (runs of bytes skipped while searching for the magic),
    ``garbage_bytes`` (the bytes in those runs).
    Dropped messages (see `dropped`): ``unknown_version``, ``unknown_kind``, ``bad_length``
    (payload length wrong for the kind), ``oversized`` (length > `MAX_PAYLOAD_LENGTH`),
    ``bad_mac`` (the MAC does not match: corrupt, forged or another token's),
    ``non_finite`` (NaN or inf number), ``bad_quality`` (finite quality outside [0, 1]),
    ``out_of_order`` (seq lower than the last accepted), ``duplicate`` (seq equal to it),
    ``truncated`` (an incomplete message when the stream ended).
    Receiver only: ``queue_overflow`` (oldest queued items discarded because a queue was
    full), ``connections`` (accepted), ``disconnects`` (connections that ended other than by
    `MeasurementReceiver.stop`), ``errors`` (socket errors on a connection or on accept),
    ``refused`` (authenticated connections turned away while the tracker was alive, and
    unauthenticated ones evicted when too many were waiting), ``idle_timeouts`` (the tracker
    sent no valid message for longer than the idle timeout).
    Authentication (receiver only): ``hellos`` (hello messages on admitted connections),
    ``auth_failures`` (connections closed for a wrong token, a message before the hello, or
    an end before it), ``auth_timeouts`` (no valid hello within the hello timeout),
    ``stranger_bytes`` (bytes received on connections that were never admitted; their garbage
    and messages are not in the other counters).
    """

    bytes_received: int = 0
    measurements: int = 0
    heartbeats: int = 0
    ball_lost: int = 0
    bad_magic: int = 0
    garbage_bytes: int = 0
    unknown_version: int = 0
    unknown_kind: int = 0
    bad_length: int = 0
    oversized: int = 0
    bad_mac: int = 0
    non_finite: int = 0
    bad_quality: int = 0
    out_of_order: int = 0
    duplicate: int = 0
    truncated: int = 0
    queue_overflow: int = 0
    connections: int = 0
    disconnects: int = 0
    errors: int = 0
    refused: int = 0
    idle_timeouts: int = 0
    hellos: int = 0
    auth_failures: int = 0
    auth_timeouts: int = 0
    stranger_bytes: int = 0

    @property
    def messages(self) -> int:
        """Valid data messages decoded: measurements, heartbeats and ball-lost notices."""
        return self.measurements + self.heartbeats + self.ball_lost

    @property
    def dropped(self) -> int:
        """Messages dropped by the decoder, for any reason (garbage bytes not included)."""
        return (
            self.unknown_version
            + self.unknown_kind
            + self.bad_length
            + self.oversized
            + self.bad_mac
            + self.non_finite
            + self.bad_quality
            + self.out_of_order
            + self.duplicate
            + self.truncated
        )

    def copy(self) -> LinkStats:
        """An independent snapshot of the counters."""
        return dataclasses.replace(self)

    def add(self, other: LinkStats) -> None:
        """Add ``other``'s counters to these."""
        for f in dataclasses.fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))

    def to_dict(self) -> dict[str, int]:
        """The counters (and `messages`, `dropped`) as a plain dict, e.g. for ``result.json``."""
        out = dataclasses.asdict(self)
        out["messages"] = self.messages
        out["dropped"] = self.dropped
        return out


# --------------------------------------------------------------------------------------------
# Encoding


def _header(kind: int, payload_length: int) -> bytes:
    return HEADER.pack(MAGIC, PROTOCOL_VERSION, kind, payload_length)


@functools.lru_cache(maxsize=16)
def _key(token: str | None) -> bytes:
    """The MAC key of ``token`` (None: `default_token`)."""
    return token_digest(default_token() if token is None else token)


def _mac(key: bytes, framed: bytes | bytearray | memoryview) -> bytes:
    return hmac.digest(key, framed, "sha256")[:MAC_SIZE]


def frame_message(kind: int, payload: bytes, token: str | None = None) -> bytes:
    """Header, ``payload`` and MAC for ``token``: any kind, unchecked (for tests and faults)."""
    framed = _header(kind, len(payload)) + payload
    return framed + _mac(_key(token), framed)


def _check_seq(seq: int) -> None:
    if not 0 <= seq <= _MAX_SEQ:
        raise ValueError(f"seq: must fit in an unsigned 32-bit integer, got {seq}")


def encode_measurement(m: BallMeasurement, token: str | None = None) -> bytes:
    """Encode a measurement (``t_arrival`` is not sent; quality is sent as a 32-bit float),
    MAC'd with ``token`` (default: `default_token`).

    Raises:
        ValueError: if ``m.seq`` does not fit in 32 unsigned bits.
    """
    _check_seq(m.seq)
    x, y, z = (float(v) for v in m.position)
    payload = _MEASUREMENT.pack(m.seq, m.t_capture, x, y, z, m.quality)
    return frame_message(KIND_MEASUREMENT, payload, token)


def encode_heartbeat(t_sent: float, token: str | None = None) -> bytes:
    """Encode a heartbeat stamped with the sender's clock ``t_sent``, s (must be finite)."""
    if not math.isfinite(t_sent):
        raise ValueError(f"t_sent: must be finite, got {t_sent}")
    return frame_message(KIND_HEARTBEAT, _HEARTBEAT.pack(t_sent), token)


def encode_hello(token: str | None = None) -> bytes:
    """Encode the hello that opens a connection, for the shared ``token``."""
    token = default_token() if token is None else token
    return frame_message(KIND_HELLO, token_digest(token), token)


def encode_ball_lost(seq: int, t_capture: float, token: str | None = None) -> bytes:
    """Encode a "ball lost" notice for frame ``seq`` exposed at ``t_capture``, s."""
    _check_seq(seq)
    if not math.isfinite(t_capture):
        raise ValueError(f"t_capture: must be finite, got {t_capture}")
    return frame_message(KIND_BALL_LOST, _BALL_LOST.pack(seq, t_capture), token)


# --------------------------------------------------------------------------------------------
# Decoding


def _magic_prefix_length(buf: bytearray) -> int:
    """Length of the longest tail of ``buf`` that is a proper prefix of `MAGIC` (0 to 3)."""
    for n in range(min(len(MAGIC) - 1, len(buf)), 0, -1):
        if buf.endswith(MAGIC[:n]):
            return n
    return 0


class MessageDecoder:
    """Incremental, validating decoder of one byte stream (one TCP connection).

    Feed it bytes as they arrive, in chunks of any size; it returns the complete valid messages
    and counts everything it drops in `stats`. It never raises on bad input. The pending
    buffer never exceeds one header plus `MAX_PAYLOAD_LENGTH` bytes (plus the last chunk).

    Args:
        clock: arrival clock, s; called once per `feed` that yields a message.
        time_offset: added to ``clock()`` for the arrival stamps, s.
        stats: counters to update (shared with a receiver); a fresh `LinkStats` by default.
        token: the shared token the MACs are checked with (default: `default_token`).
    """

    def __init__(
        self,
        clock: Callable[[], float] = time.monotonic,
        time_offset: float = 0.0,
        stats: LinkStats | None = None,
        token: str | None = None,
    ) -> None:
        self._mac_key = _key(token)
        self.clock = clock
        self.time_offset = time_offset
        self.stats = LinkStats() if stats is None else stats
        self._buf = bytearray()
        self._in_garbage = False
        self._last_seq: int | None = None

    @property
    def pending(self) -> int:
        """Bytes buffered that do not yet form a complete message."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[Message]:
        """Append ``data`` to the stream; return the messages it completes, in order."""
        self.stats.bytes_received += len(data)
        self._buf += data
        out: list[Message] = []
        t_arrival: float | None = None
        buf = self._buf
        while self._synchronise() and len(buf) >= HEADER.size:
            fault = self._header_fault(0)
            if fault is None:
                length = HEADER.unpack_from(buf)[3]
                end = HEADER.size + length + MAC_SIZE
                if len(buf) < end:
                    if self._complete_message_after(1) is None:
                        break  # wait for the rest
                    fault = "bad_mac"  # a whole valid message inside its frame: a bogus header
                elif not hmac.compare_digest(
                    _mac(self._mac_key, buf[: end - MAC_SIZE]), buf[end - MAC_SIZE : end]
                ):
                    fault = "bad_mac"
            if fault is not None:
                # the header is not trusted: drop its magic only and resynchronise (a real magic
                # may begin inside a corrupt header; "BCAT" cannot overlap itself)
                setattr(self.stats, fault, getattr(self.stats, fault) + 1)
                del buf[: len(MAGIC)]
                continue
            _, _, kind, _ = HEADER.unpack_from(buf)
            payload = bytes(buf[HEADER.size : end - MAC_SIZE])
            del buf[:end]
            if t_arrival is None:
                t_arrival = self.clock() + self.time_offset
            message = self._decode(kind, payload, t_arrival)
            if message is not None:
                out.append(message)
        return out

    def _header_fault(self, i: int) -> str | None:
        """Why the header at ``self._buf[i:]`` cannot start a message (a counter), or None."""
        _, version, kind, length = HEADER.unpack_from(self._buf, i)
        if version != PROTOCOL_VERSION:
            return "unknown_version"
        if length > MAX_PAYLOAD_LENGTH:
            return "oversized"
        expected = _PAYLOAD_LENGTH.get(kind)
        if expected is not None and length != expected:
            return "bad_length"
        return None

    def _complete_message_after(self, start: int) -> int | None:
        """Where in the buffer, from ``start``, a complete message with a valid MAC begins."""
        buf = self._buf
        i = buf.find(MAGIC, start)
        while 0 <= i <= len(buf) - HEADER.size:
            if self._header_fault(i) is None:
                end = i + HEADER.size + HEADER.unpack_from(buf, i)[3] + MAC_SIZE
                if end <= len(buf) and hmac.compare_digest(
                    _mac(self._mac_key, buf[i : end - MAC_SIZE]), buf[end - MAC_SIZE : end]
                ):
                    return i
            i = buf.find(MAGIC, i + 1)
        return None

    def finish(self) -> None:
        """End of the stream: count an incomplete message as truncated; reset for a new stream.

        Pending bytes (even a lone partial magic such as ``b"BC"``) count as one truncated
        message. The counters are kept; the sequence check starts afresh.
        """
        if self._buf:
            self.stats.truncated += 1
        self._buf.clear()
        self._in_garbage = False
        self._last_seq = None

    def _synchronise(self) -> bool:
        """Discard bytes before the next magic; True if the buffer now starts with it."""
        index = self._buf.find(MAGIC)
        # Without a magic, keep a tail that may be the beginning of one split across chunks.
        skip = index if index >= 0 else len(self._buf) - _magic_prefix_length(self._buf)
        if skip > 0:
            if not self._in_garbage:  # one count per run of skipped bytes
                self.stats.bad_magic += 1
                self._in_garbage = True
            self.stats.garbage_bytes += skip
            del self._buf[:skip]
        if index < 0:
            return False
        self._in_garbage = False
        return True

    def _decode(self, kind: int, payload: bytes, t_arrival: float) -> Message | None:
        """Validate one authenticated message; count and return None if it is dropped."""
        s = self.stats
        if kind not in _PAYLOAD_LENGTH:  # a newer sender's kind: skipped by its length
            s.unknown_kind += 1
            return None
        if kind == KIND_HEARTBEAT:
            (t_sent,) = _HEARTBEAT.unpack(payload)
            if not math.isfinite(t_sent):
                s.non_finite += 1
                return None
            s.heartbeats += 1
            return Heartbeat(t_sent=t_sent, t_arrival=t_arrival)
        if kind == KIND_HELLO:
            s.hellos += 1
            return Hello(digest=payload, t_arrival=t_arrival)
        if kind == KIND_BALL_LOST:
            seq, t_capture = _BALL_LOST.unpack(payload)
            if not math.isfinite(t_capture):
                s.non_finite += 1
                return None
            if not self._accept_seq(seq):
                return None
            s.ball_lost += 1
            return BallLost(seq=seq, t_capture=t_capture, t_arrival=t_arrival)
        seq, t_capture, x, y, z, quality = _MEASUREMENT.unpack(payload)
        if not all(math.isfinite(v) for v in (t_capture, x, y, z, quality, t_arrival)):
            s.non_finite += 1
            return None
        if not 0.0 <= quality <= 1.0:
            s.bad_quality += 1
            return None
        if not self._accept_seq(seq):
            return None
        s.measurements += 1
        return BallMeasurement(
            seq=seq,
            t_capture=t_capture,
            t_arrival=t_arrival,
            position=np.array([x, y, z], dtype=np.float64),
            quality=quality,
        )

    def _accept_seq(self, seq: int) -> bool:
        """Strictly increasing seq per stream (measurements and ball-lost notices share it)."""
        last = self._last_seq
        if last is not None and seq <= last:
            if seq == last:
                self.stats.duplicate += 1
            else:
                self.stats.out_of_order += 1
            return False
        self._last_seq = seq
        return True


# --------------------------------------------------------------------------------------------
# Sender (tracker side)


class MeasurementSender:
    """TCP client on the tracker side (TCP_NODELAY, one message per `send`).

    `connect` opens the connection with a hello carrying ``token``; the receiver admits the
    connection only if its token is the same.

    Args:
        host, port: the controller's `MeasurementReceiver`.
        token: the shared token (default: `default_token`, i.e. ``$BALLCATCH_LINK_TOKEN`` or
            `DEFAULT_TOKEN`).
    """

    def __init__(
        self, host: str = "127.0.0.1", port: int = 47474, token: str | None = None
    ) -> None:
        self.host = host
        self.port = port
        self.token = default_token() if token is None else token
        self.messages_sent = 0
        self.bytes_sent = 0  # on the current connection, the hello included
        self._sock: socket.socket | None = None

    @classmethod
    def from_config(cls, cfg: PerceptionConfig, token: str | None = None) -> MeasurementSender:
        """A sender to ``cfg.link_host:cfg.link_port``."""
        return cls(host=cfg.link_host, port=cfg.link_port, token=token)

    @property
    def connected(self) -> bool:
        """True between a successful `connect` and `close` (or a failed send)."""
        return self._sock is not None

    def connect(self, timeout: float = 2.0) -> None:
        """Connect and send the hello, waiting at most ``timeout`` s; later sends also time out
        after ``timeout``.

        Raises:
            OSError: if the connection fails (refused, timed out, ...).
        """
        self.close()
        sock = socket.create_connection((self.host, self.port), timeout=timeout)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock
        self.bytes_sent = 0
        self.send_raw(encode_hello(self.token))

    def send(self, m: BallMeasurement) -> None:
        """Send one measurement. Raises `ConnectionError` / `OSError` if the link is down."""
        self._send(encode_measurement(m, self.token))

    def send_heartbeat(self, t_sent: float | None = None) -> None:
        """Send a heartbeat stamped ``t_sent`` s (default: ``time.monotonic()``)."""
        self._send(encode_heartbeat(time.monotonic() if t_sent is None else t_sent, self.token))

    def send_ball_lost(self, seq: int, t_capture: float) -> None:
        """Tell the controller the ball was lost at frame ``seq`` (exposed at ``t_capture`` s)."""
        self._send(encode_ball_lost(seq, t_capture, self.token))

    def send_raw(self, data: bytes) -> None:
        """Send ``data`` as it is (not counted as a message): for tests and fault injection."""
        if self._sock is None:
            raise ConnectionError("MeasurementSender is not connected")
        try:
            self._sock.sendall(data)
        except OSError:
            self.close()
            raise
        self.bytes_sent += len(data)

    def close(self) -> None:
        """Close the connection (idempotent)."""
        sock, self._sock = self._sock, None
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            sock.close()

    def _send(self, data: bytes) -> None:
        self.send_raw(data)
        self.messages_sent += 1

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Receiver (controller side)


@dataclass
class _Pending:
    """A connection that has not yet sent its hello."""

    sock: socket.socket
    decoder: MessageDecoder
    deadline: float  # time.monotonic() by which the hello must have arrived


class MeasurementReceiver:
    """TCP server on the controller side; validates, counts and queues what the tracker sends.

    Admission: every connection must open with a hello carrying the shared ``token``
    (`MeasurementSender.connect` sends it). Until then it is *pending*: its bytes go to a
    decoder of its own, nothing it sends is queued or counted as the tracker's, and it is
    closed if the first valid message is not a hello with the right token, or a message fails
    its MAC (another token's), or it ends first (``auth_failures``), or no hello came within
    ``hello_timeout`` s (``auth_timeouts``), however many bytes it trickles.
    At most ``max_pending`` connections wait at once (a newcomer beyond evicts the oldest), so
    strangers cannot occupy the receiver; none of this touches the admitted tracker.

    One tracker at a time. Liveness is counted in valid messages only (measurements,
    heartbeats, ball-lost notices): garbage, dropped messages and bytes of any kind do not keep
    a connection alive. An authenticated newcomer replaces the tracker only if the tracker has
    sent no valid message for ``takeover_after`` s (a restarted tracker whose old connection is
    half dead); while the tracker is alive, newcomers are refused and counted. When the tracker
    disconnects, its socket fails, or it sends no valid message for ``idle_timeout`` s,
    `connection_lost` is set and stays set (latched, also across a reconnection) until
    `clear_connection_lost`, so the controller sees every loss (`lost_at` says when). The
    sequence check restarts with each connection. Messages are decoded outside the lock that
    `poll` takes, so a flood of input cannot stall the controller's polling.

    Args:
        host: address to bind (loopback by default: the tracker runs on this machine).
        port: port to bind; 0 picks an ephemeral port (read `port` after `start`).
        clock: arrival clock, s (default ``time.monotonic``).
        time_offset: added to ``clock()`` for the arrival stamps, s; settable later (e.g. to
            ``-t_release`` to get episode time).
        max_queue: measurements kept until `poll`; when full the oldest is discarded and
            ``stats.queue_overflow`` counted. Same bound for the ball-lost notices.
        idle_timeout: s without a valid message from the tracker after which the connection
            counts as lost (the tracker sends heartbeats when it sees no ball).
        takeover_after: s without a valid message after which an authenticated newcomer may
            replace the tracker.
        token: the shared token (default: `default_token`).
        hello_timeout: s a new connection has to send its hello.
        max_pending: connections that may wait for their hello at once.
    """

    THREAD_NAME = "ballcatch-link-receiver"

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        clock: Callable[[], float] = time.monotonic,
        time_offset: float = 0.0,
        max_queue: int = 1024,
        idle_timeout: float = 2.0,
        takeover_after: float = 1.0,
        token: str | None = None,
        hello_timeout: float = 1.0,
        max_pending: int = 8,
    ) -> None:
        if max_queue < 1:
            raise ValueError(f"max_queue: must be >= 1, got {max_queue}")
        if max_pending < 1:
            raise ValueError(f"max_pending: must be >= 1, got {max_pending}")
        self.idle_timeout = idle_timeout
        self.takeover_after = takeover_after
        self.hello_timeout = hello_timeout
        self.max_pending = max_pending
        self._token = default_token() if token is None else token
        self._digest = token_digest(self._token)
        self._last_valid = 0.0  # time.monotonic() of the tracker's last valid message
        self.host = host
        self._requested_port = port
        self._clock = clock
        self.time_offset = time_offset
        self._cond = threading.Condition()  # guards stats, queues and the last_* fields
        self._stats = LinkStats()
        self._measurements: deque[BallMeasurement] = deque(maxlen=max_queue)
        self._lost_notices: deque[BallLost] = deque(maxlen=max_queue)
        self._last_heartbeat: Heartbeat | None = None
        self._last_arrival: float | None = None
        self._lost_at: float | None = None
        self._decoded_bytes = 0  # the tracker's bytes whose messages are delivered
        self._connected = threading.Event()
        self._connection_lost = threading.Event()
        self._stopping = threading.Event()
        self._listener: socket.socket | None = None
        self._wake_r: socket.socket | None = None
        self._wake_w: socket.socket | None = None
        self._selector: selectors.BaseSelector | None = None
        self._conn: socket.socket | None = None
        self._decoder: MessageDecoder | None = None
        self._pending: dict[socket.socket, _Pending] = {}  # insertion order: oldest first
        self._thread: threading.Thread | None = None
        self._idle_flagged = False

    @classmethod
    def from_config(
        cls,
        cfg: PerceptionConfig,
        *,
        clock: Callable[[], float] = time.monotonic,
        time_offset: float = 0.0,
        max_queue: int = 1024,
        token: str | None = None,
    ) -> MeasurementReceiver:
        """A receiver on ``cfg.link_host:cfg.link_port`` (other arguments as the constructor)."""
        return cls(
            cfg.link_host,
            cfg.link_port,
            clock=clock,
            time_offset=time_offset,
            max_queue=max_queue,
            token=token,
        )

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> None:
        """Bind, listen and start the background thread.

        Raises:
            RuntimeError: if already started. OSError: if the address cannot be bound.
        """
        if self._thread is not None:
            raise RuntimeError("MeasurementReceiver already started")
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            listener.bind((self.host, self._requested_port))
            listener.listen(8)
            listener.setblocking(False)
        except OSError:
            listener.close()
            raise
        self._listener = listener
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._selector = selectors.DefaultSelector()
        self._selector.register(listener, selectors.EVENT_READ, "accept")
        self._selector.register(self._wake_r, selectors.EVENT_READ, "wake")
        self._stopping.clear()
        self._thread = threading.Thread(target=self._run, name=self.THREAD_NAME, daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the thread (joined for at most ``timeout`` s) and close all sockets; idempotent.

        Stopping does not count as a disconnect nor set `connection_lost`.
        """
        thread = self._thread
        if thread is None:
            return
        self._stopping.set()
        if self._wake_w is not None:
            with contextlib.suppress(OSError):
                self._wake_w.send(b"x")
        thread.join(timeout)
        self._close_all()
        self._thread = None

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # -- state -------------------------------------------------------------------------------

    @property
    def port(self) -> int:
        """The bound port once started (the requested one before)."""
        if self._listener is not None:
            return int(self._listener.getsockname()[1])
        return self._requested_port

    @property
    def stats(self) -> LinkStats:
        """A snapshot of the counters."""
        with self._cond:
            return self._stats.copy()

    @property
    def connected(self) -> bool:
        """True while an admitted tracker is connected."""
        return self._connected.is_set()

    @property
    def pending(self) -> int:
        """Connections waiting for their hello."""
        return len(self._pending)

    @property
    def connection_lost(self) -> bool:
        """True once the tracker went away or fell silent; latched until
        `clear_connection_lost`."""
        return self._connection_lost.is_set()

    @property
    def lost_at(self) -> float | None:
        """The receiver's clock (plus offset) when `connection_lost` was set, s; None if not."""
        with self._cond:
            return self._lost_at if self._connection_lost.is_set() else None

    def clear_connection_lost(self) -> None:
        """Acknowledge a reported connection loss."""
        with self._cond:
            self._connection_lost.clear()
            self._lost_at = None

    @property
    def last_heartbeat(self) -> Heartbeat | None:
        """The most recent heartbeat, None before the first."""
        with self._cond:
            return self._last_heartbeat

    @property
    def last_arrival(self) -> float | None:
        """Arrival stamp of the most recent valid message of any kind, s; None before."""
        with self._cond:
            return self._last_arrival

    def wait_connected(self, timeout: float) -> bool:
        """Block until a tracker is admitted or ``timeout`` s passed; return `connected`."""
        return self._connected.wait(timeout)

    def wait_connection_lost(self, timeout: float) -> bool:
        """Block until `connection_lost` or ``timeout`` s passed; return `connection_lost`."""
        return self._connection_lost.wait(timeout)

    def wait_bytes(self, n: int, timeout: float) -> bool:
        """Block until the tracker's connections delivered ``n`` bytes in all (hellos included)
        and they are decoded, the connection is lost, or ``timeout`` s passed; True if the
        bytes are in (a caller that knows what the tracker sent can wait for exactly that)."""
        with self._cond:
            self._cond.wait_for(
                lambda: self._decoded_bytes >= n or self._connection_lost.is_set(), timeout
            )
            return self._decoded_bytes >= n

    # -- data --------------------------------------------------------------------------------

    def poll(self) -> list[BallMeasurement]:
        """All measurements received since the last call, oldest first; never blocks."""
        with self._cond:
            out = list(self._measurements)
            self._measurements.clear()
        return out

    def wait_for(self, n: int, timeout: float) -> list[BallMeasurement]:
        """Wait until ``n`` measurements are queued or ``timeout`` s passed, then `poll`."""
        with self._cond:
            self._cond.wait_for(lambda: len(self._measurements) >= n, timeout)
            out = list(self._measurements)
            self._measurements.clear()
        return out

    def poll_ball_lost(self) -> list[BallLost]:
        """All "ball lost" notices received since the last call, oldest first."""
        with self._cond:
            out = list(self._lost_notices)
            self._lost_notices.clear()
        return out

    # -- background thread -------------------------------------------------------------------

    def _now(self) -> float:
        return self._clock() + self.time_offset

    def _run(self) -> None:
        selector = self._selector
        assert selector is not None
        try:
            while not self._stopping.is_set():
                try:
                    events = selector.select(timeout=0.05)
                except OSError:
                    break
                for key, _ in events:
                    if self._stopping.is_set():
                        break
                    if key.data == "accept":
                        self._accept()
                    elif key.data == "conn":
                        self._read()
                    elif key.data == "pending":
                        self._read_pending(key.fileobj)  # type: ignore[arg-type]
                self._check_timeouts()
        finally:
            self._drop_connection(lost=False)
            for sock in list(self._pending):
                self._close_pending(sock)

    def _accept(self) -> None:
        assert self._listener is not None and self._selector is not None
        try:
            conn, _ = self._listener.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            with self._cond:
                self._stats.errors += 1
            self._stopping.wait(0.05)  # e.g. out of file descriptors: don't spin
            return
        if len(self._pending) >= self.max_pending:  # evict the oldest waiting connection
            oldest = next(iter(self._pending))
            self._close_pending(oldest, counter="refused")
        conn.setblocking(False)
        with contextlib.suppress(OSError):
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            conn.setsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE, 1)
        decoder = MessageDecoder(clock=self._now, token=self._token)  # own counters till admitted
        self._pending[conn] = _Pending(conn, decoder, time.monotonic() + self.hello_timeout)
        self._selector.register(conn, selectors.EVENT_READ, "pending")

    def _close_pending(self, sock: socket.socket, counter: str | None = None) -> None:
        """Close a connection that was not admitted; its bytes count as a stranger's."""
        entry = self._pending.pop(sock, None)
        if entry is None:
            return
        if self._selector is not None:
            with contextlib.suppress(KeyError, ValueError, OSError):
                self._selector.unregister(sock)
        with contextlib.suppress(OSError):
            sock.close()
        with self._cond:
            self._stats.stranger_bytes += entry.decoder.stats.bytes_received
            if counter is not None:
                setattr(self._stats, counter, getattr(self._stats, counter) + 1)

    def _read_pending(self, sock: socket.socket) -> None:
        entry = self._pending.get(sock)
        if entry is None:
            return
        try:
            data = sock.recv(_RECV_CHUNK)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._close_pending(sock, counter="auth_failures")
            return
        if not data:
            self._close_pending(sock, counter="auth_failures")  # went away before its hello
            return
        try:
            messages = entry.decoder.feed(data)
        except Exception:  # a decoder bug must not kill the thread
            self._close_pending(sock, counter="auth_failures")
            return
        if entry.decoder.stats.bad_mac:  # a message under another token (or forged)
            self._close_pending(sock, counter="auth_failures")
            return
        if not messages:
            return  # garbage or a partial message: it does not extend the hello deadline
        first = messages[0]
        if not (isinstance(first, Hello) and hmac.compare_digest(first.digest, self._digest)):
            self._close_pending(sock, counter="auth_failures")
            return
        self._admit(entry, messages[1:])

    def _tracker_alive(self) -> bool:
        return self._conn is not None and time.monotonic() - self._last_valid < self.takeover_after

    def _admit(self, entry: _Pending, messages: list[Message]) -> None:
        """An authenticated connection: the tracker unless the current one is alive."""
        assert self._selector is not None
        sock = entry.sock
        if self._tracker_alive():
            self._close_pending(sock, counter="refused")  # keep the live tracker
            return
        self._pending.pop(sock)
        self._drop_connection(lost=True)  # a restarted tracker replaces a silent one
        with contextlib.suppress(KeyError, ValueError, OSError):
            self._selector.modify(sock, selectors.EVENT_READ, "conn")
        self._conn = sock
        self._last_valid = time.monotonic()  # the hello is a valid message
        self._idle_flagged = False
        decoder = entry.decoder
        with self._cond:
            self._stats.add(decoder.stats)  # what it sent so far (its hello included) is ours
            decoder.stats = self._stats
            self._decoder = decoder
            self._stats.connections += 1
            for message in messages:
                self._deliver(message)
            self._decoded_bytes = self._stats.bytes_received
            self._cond.notify_all()
        self._connected.set()

    def _read(self) -> None:
        conn = self._conn
        if conn is None:
            return
        try:
            data = conn.recv(_RECV_CHUNK)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._drop_connection(lost=True, error=True)
            return
        if not data:
            self._drop_connection(lost=True)
            return
        try:
            decoder = self._decoder
            assert decoder is not None
            messages = decoder.feed(data)  # outside the lock: poll() never waits for parsing
            with self._cond:
                for message in messages:
                    self._deliver(message)
                self._decoded_bytes = self._stats.bytes_received
                self._cond.notify_all()
        except Exception:  # a decoder bug must not kill the thread: drop the connection
            self._drop_connection(lost=True, error=True)
            return
        if any(not isinstance(m, Hello) for m in messages):  # only valid data is liveness
            self._last_valid = time.monotonic()
            self._idle_flagged = False

    def _check_timeouts(self) -> None:
        """Close connections that did not say hello in time; flag a tracker that has gone
        silent (a hung tracker, a pulled cable, or a peer sending only garbage)."""
        now = time.monotonic()
        for sock, entry in list(self._pending.items()):
            if now > entry.deadline:
                self._close_pending(sock, counter="auth_timeouts")
        if self._conn is None or self._idle_flagged:
            return
        if now - self._last_valid > self.idle_timeout:
            self._idle_flagged = True
            with self._cond:
                self._stats.idle_timeouts += 1
                self._flag_lost()

    def _flag_lost(self) -> None:
        """Set `connection_lost` (called with the lock held)."""
        if not self._connection_lost.is_set():
            self._lost_at = self._now()
        self._connection_lost.set()
        self._cond.notify_all()

    def _deliver(self, message: Message) -> None:
        """Queue one valid message (called with the lock held)."""
        if isinstance(message, Hello):
            return  # a repeated hello on an admitted connection: nothing to deliver
        self._last_arrival = message.t_arrival
        if isinstance(message, Heartbeat):
            self._last_heartbeat = message
            return
        if isinstance(message, BallMeasurement):
            self._push(self._measurements, message)
        else:
            self._push(self._lost_notices, message)

    def _push(self, queue: deque[_T], item: _T) -> None:
        """Append to a bounded queue, counting the oldest item it discards when full."""
        if len(queue) == queue.maxlen:
            self._stats.queue_overflow += 1
        queue.append(item)

    def _drop_connection(self, *, lost: bool, error: bool = False) -> None:
        """Close the tracker's connection, if any; count it and flag the loss if ``lost``."""
        conn, self._conn = self._conn, None
        if conn is None:
            return
        self._connected.clear()
        if self._selector is not None:
            with contextlib.suppress(KeyError, ValueError, OSError):
                self._selector.unregister(conn)
        with contextlib.suppress(OSError):
            conn.close()
        with self._cond:
            if self._decoder is not None:
                self._decoder.finish()
                self._decoder = None
            if lost:
                self._stats.disconnects += 1
                self._flag_lost()
            if error:
                self._stats.errors += 1
            self._cond.notify_all()

    def _close_all(self) -> None:
        self._drop_connection(lost=False)
        for sock in list(self._pending):
            self._close_pending(sock)
        if self._selector is not None:
            with contextlib.suppress(OSError):
                self._selector.close()
        for sock in (self._listener, self._wake_r, self._wake_w):
            if sock is not None:
                with contextlib.suppress(OSError):
                    sock.close()
        self._selector = None
        self._listener = self._wake_r = self._wake_w = None
