"""The tracker -> controller TCP link: wire format, validating decoder, sender and receiver."""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import math
import socket
import struct
import threading
import time
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ballcatch.config import PerceptionConfig
from ballcatch.perception.link import (
    HEADER,
    KIND_BALL_LOST,
    KIND_HEARTBEAT,
    KIND_HELLO,
    KIND_MEASUREMENT,
    MAC_SIZE,
    MAGIC,
    MAX_PAYLOAD_LENGTH,
    PROTOCOL_VERSION,
    BallLost,
    Heartbeat,
    LinkStats,
    MeasurementReceiver,
    MeasurementSender,
    MessageDecoder,
    default_token,
    encode_ball_lost,
    encode_heartbeat,
    encode_hello,
    encode_measurement,
    frame_message,
    token_digest,
)
from ballcatch.perception.measurement import BallMeasurement

TIMEOUT = 2.0  # s, upper bound of every wait


def meas(seq: int, quality: float = 0.75, t_capture: float | None = None) -> BallMeasurement:
    """A measurement whose numbers are not round (quality exactly representable in f32)."""
    return BallMeasurement(
        seq=seq,
        t_capture=0.01 * seq + 1e-9 if t_capture is None else t_capture,
        t_arrival=0.0,
        position=np.array([0.1 * seq - 1.0 / 3.0, math.pi * seq, -2.5e-3 * seq + 1e-12]),
        quality=quality,
    )


def raw_measurement(
    seq: int,
    position: tuple[float, float, float] = (0.5, 0.25, 1.0),
    quality: float = 0.5,
    t_capture: float = 0.125,
    version: int = PROTOCOL_VERSION,
    kind: int = KIND_MEASUREMENT,
) -> bytes:
    """A measurement message packed by hand (with a valid MAC), to bypass the encoder's
    checks."""
    payload = struct.pack("<Iddddf", seq, t_capture, *position, quality)
    return signed(HEADER.pack(MAGIC, version, kind, len(payload)) + payload)


def signed(framed: bytes, token: str | None = None) -> bytes:
    """Header and payload with the MAC of ``token`` appended."""
    key = token_digest(default_token() if token is None else token)
    return framed + hmac.digest(key, framed, "sha256")[:MAC_SIZE]


def seqs(messages: list) -> list[int]:
    return [m.seq for m in messages]


def fixed_clock(value: float) -> Callable[[], float]:
    return lambda: value


def wait_until(predicate: Callable[[], bool], timeout: float = TIMEOUT) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.002)
    return predicate()


HELLO = encode_hello(default_token())


def raw_client(port: int, hello: bytes | None = HELLO) -> socket.socket:
    """A client that writes bytes as given; it opens with the tracker's hello unless None."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    if hello is not None:
        sock.sendall(hello)
    return sock


# --------------------------------------------------------------------------------------------
# Wire format


def test_layout_is_the_documented_one() -> None:
    m = BallMeasurement(
        seq=7, t_capture=1.5, t_arrival=9.0, position=np.array([1.0, -2.0, 0.25]), quality=0.5
    )
    data = encode_measurement(m, token="secret")
    assert len(data) == 8 + 40 + 8
    assert data[:8] == b"BCAT\x02\x01\x28\x00"
    assert data[8:48] == struct.pack("<Iddddf", 7, 1.5, 1.0, -2.0, 0.25, 0.5)
    key = hashlib.sha256(b"ballcatch-link-v1:secret").digest()
    assert data[48:] == hmac.new(key, data[:48], hashlib.sha256).digest()[:8]
    assert encode_heartbeat(2.0)[:16] == b"BCAT\x02\x02\x08\x00" + struct.pack("<d", 2.0)
    assert encode_ball_lost(3, 0.5)[:20] == b"BCAT\x02\x03\x0c\x00" + struct.pack("<Id", 3, 0.5)
    hello = encode_hello("secret")
    assert hello[:40] == b"BCAT\x02\x04\x20\x00" + key and len(hello) == 48
    assert encode_heartbeat(2.0) == signed(b"BCAT\x02\x02\x08\x00" + struct.pack("<d", 2.0))


def test_encoder_rejects_what_the_wire_cannot_carry() -> None:
    with pytest.raises(ValueError, match="seq"):
        encode_measurement(meas(2**32))
    with pytest.raises(ValueError, match="seq"):
        encode_measurement(meas(-1))
    with pytest.raises(ValueError, match="t_sent"):
        encode_heartbeat(math.nan)
    with pytest.raises(ValueError, match="t_capture"):
        encode_ball_lost(1, math.inf)
    encode_measurement(meas(2**32 - 1))  # the largest seq fits


# --------------------------------------------------------------------------------------------
# Decoder


def test_decoder_round_trip_exact_and_stamped_by_its_clock() -> None:
    sent = [meas(i) for i in range(5)]
    dec = MessageDecoder(clock=fixed_clock(100.0), time_offset=-40.0)
    got = dec.feed(b"".join(encode_measurement(m) for m in sent))
    assert seqs(got) == [0, 1, 2, 3, 4]
    for a, b in zip(sent, got, strict=True):
        assert isinstance(b, BallMeasurement)
        assert b.t_capture == a.t_capture
        assert np.array_equal(b.position, a.position)
        assert b.position.dtype == np.float64
        assert b.quality == a.quality
        assert b.t_arrival == 60.0
    assert dec.stats == LinkStats(bytes_received=5 * 56, measurements=5)
    assert dec.pending == 0


def _mixed_stream() -> bytes:
    return (
        encode_measurement(meas(1))
        + encode_heartbeat(3.25)
        + encode_measurement(meas(2))
        + encode_ball_lost(3, 0.5)
        + encode_measurement(meas(4))
    )


def test_decoder_one_byte_at_a_time() -> None:
    data = _mixed_stream()
    dec = MessageDecoder(clock=fixed_clock(1.0))
    got = []
    for i in range(len(data)):
        got += dec.feed(data[i : i + 1])
    assert [type(m) for m in got] == [
        BallMeasurement,
        Heartbeat,
        BallMeasurement,
        BallLost,
        BallMeasurement,
    ]
    assert got[1] == Heartbeat(t_sent=3.25, t_arrival=1.0)
    assert got[3] == BallLost(seq=3, t_capture=0.5, t_arrival=1.0)
    assert dec.stats == LinkStats(
        bytes_received=len(data), measurements=3, heartbeats=1, ball_lost=1
    )
    dec.finish()
    assert dec.stats.truncated == 0


def test_decoder_split_at_every_byte_boundary() -> None:
    data = _mixed_stream()
    for cut in range(len(data) + 1):
        dec = MessageDecoder(clock=fixed_clock(1.0))
        got = dec.feed(data[:cut]) + dec.feed(data[cut:])
        assert len(got) == 5, cut
        assert dec.stats.messages == 5 and dec.stats.dropped == 0 and dec.stats.bad_magic == 0


def test_decoder_resynchronises_after_garbage() -> None:
    # garbage before, between (with a partial magic "BCA" in it) and an extra "B" right before
    # a real magic: three runs of skipped bytes.
    data = (
        b"\x00\xffjunk"
        + encode_measurement(meas(1))
        + b"BCAzz"
        + encode_measurement(meas(2))
        + b"B"
        + encode_measurement(meas(3))
    )
    for chunk in (len(data), 1, 7):
        dec = MessageDecoder()
        got = []
        for i in range(0, len(data), chunk):
            got += dec.feed(data[i : i + chunk])
        assert seqs(got) == [1, 2, 3], chunk
        assert dec.stats.bad_magic == 3, chunk
        assert dec.stats.garbage_bytes == 6 + 5 + 1, chunk
        assert dec.stats.dropped == 0


def test_decoder_keeps_no_garbage_in_memory() -> None:
    dec = MessageDecoder()
    assert dec.feed(bytes(100_000)) == []
    assert dec.pending == 0
    assert dec.feed(b"xxBC") == []
    assert dec.pending == 2  # a possible magic start is kept
    assert dec.stats.bad_magic == 1 and dec.stats.garbage_bytes == 100_002


def test_decoder_truncated_at_stream_end() -> None:
    dec = MessageDecoder()
    full = encode_measurement(meas(2))
    got = dec.feed(encode_measurement(meas(1)) + full[:-3])
    assert seqs(got) == [1]
    assert dec.pending == len(full) - 3
    dec.finish()
    assert dec.stats.truncated == 1 and dec.pending == 0
    # a header cut inside the magic also counts
    dec.feed(b"BC")
    dec.finish()
    assert dec.stats.truncated == 2
    dec.finish()  # nothing pending: nothing counted
    assert dec.stats.truncated == 2
    # after finish, the stream (and the seq check) starts afresh
    assert seqs(dec.feed(encode_measurement(meas(0)))) == [0]


def test_decoder_oversized_length_is_not_trusted() -> None:
    dec = MessageDecoder()
    huge = HEADER.pack(MAGIC, PROTOCOL_VERSION, KIND_MEASUREMENT, MAX_PAYLOAD_LENGTH + 1)
    got = dec.feed(huge + encode_measurement(meas(1)))
    assert seqs(got) == [1]  # the decoder did not wait for (or swallow) the announced payload
    # only the magic is dropped: the rest of the header is scanned as garbage
    assert dec.stats.oversized == 1 and (dec.stats.bad_magic, dec.stats.garbage_bytes) == (1, 4)
    assert dec.feed(HEADER.pack(MAGIC, PROTOCOL_VERSION, KIND_HEARTBEAT, 0xFFFF)) == []
    assert dec.pending == 0
    assert dec.stats.oversized == 2 and dec.stats.dropped == 2


def test_decoder_unknown_version_kind_and_bad_length_are_skipped() -> None:
    dec = MessageDecoder()
    data = (
        raw_measurement(1, version=1)  # an old sender: its header is not trusted
        + encode_measurement(meas(2))
        + frame_message(9, b"\x01\x02\x03\x04\x05")  # a newer kind, authenticated
        + encode_measurement(meas(3))
        + frame_message(KIND_MEASUREMENT, bytes(39))
        + HEADER.pack(MAGIC, PROTOCOL_VERSION, KIND_HEARTBEAT, 0)
        + encode_measurement(meas(4))
    )
    got = dec.feed(data)
    assert seqs(got) == [2, 3, 4]
    s = dec.stats
    assert (s.unknown_version, s.unknown_kind, s.bad_length) == (1, 1, 2)
    # an authenticated unknown kind is skipped by its length (forward compatible); any header
    # that is not trusted loses its magic only and the rest is scanned as garbage
    assert s.bad_magic == 3 and s.garbage_bytes == (4 + 40 + 8) + (4 + 39 + 8) + 4
    assert s.dropped == 4 and s.measurements == 3


def test_a_forged_or_corrupt_message_fails_its_mac() -> None:
    dec = MessageDecoder()
    good = encode_measurement(meas(1))
    flipped = bytearray(encode_measurement(meas(2)))
    flipped[12] ^= 0x40  # one bit of t_capture
    other = encode_measurement(meas(5), token="not ours")
    data = bytes(flipped) + other + good[:-1] + bytes([good[-1] ^ 1]) + encode_measurement(meas(3))
    assert seqs(dec.feed(data)) == [3]
    assert dec.stats.bad_mac == 3 and dec.stats.dropped == 3
    # a forged high seq cannot block the tracker's next messages
    forged = raw_measurement(4_000_000_000)[:-MAC_SIZE] + bytes(MAC_SIZE)
    assert seqs(dec.feed(forged + encode_measurement(meas(4)))) == [4]


def test_a_wrong_length_does_not_swallow_the_messages_behind_it() -> None:
    dec = MessageDecoder()
    data = HEADER.pack(MAGIC, PROTOCOL_VERSION, KIND_MEASUREMENT, 250) + b"".join(
        encode_measurement(meas(k)) for k in range(1, 8)
    )
    assert seqs(dec.feed(data)) == [1, 2, 3, 4, 5, 6, 7]
    assert dec.stats.bad_length == 1
    # an unknown kind announcing 250 bytes, with no valid MAC: the messages inside are found
    # as soon as they are complete, without waiting for the 250 bytes
    dec = MessageDecoder()
    bogus = HEADER.pack(MAGIC, PROTOCOL_VERSION, 99, 250)
    assert seqs(dec.feed(bogus + encode_measurement(meas(1)))) == [1]
    assert dec.stats.bad_mac == 1


def test_decoder_rejects_non_finite_numbers_and_bad_quality() -> None:
    dec = MessageDecoder()
    data = (
        raw_measurement(1, position=(math.nan, 0.0, 0.0))
        + raw_measurement(2, position=(0.0, math.inf, 0.0))
        + raw_measurement(3, t_capture=-math.inf)
        + raw_measurement(4, quality=math.nan)
        + raw_measurement(5, quality=1.5)
        + raw_measurement(6, quality=-0.25)
        + frame_message(KIND_HEARTBEAT, struct.pack("<d", math.nan))
        + frame_message(KIND_BALL_LOST, struct.pack("<Id", 7, math.inf))
        + raw_measurement(8, quality=1.0)
        + raw_measurement(9, quality=0.0)
    )
    got = dec.feed(data)
    assert seqs(got) == [8, 9]
    assert dec.stats.non_finite == 6
    assert dec.stats.bad_quality == 2
    assert dec.stats.dropped == 8


def test_decoder_drops_out_of_order_and_duplicate_seq() -> None:
    dec = MessageDecoder()
    order = [1, 2, 2, 1, 5, 3, 6, 6, 7]
    got = dec.feed(b"".join(encode_measurement(meas(i)) for i in order))
    assert seqs(got) == [1, 2, 5, 6, 7]
    assert dec.stats.duplicate == 2
    assert dec.stats.out_of_order == 2
    # ball-lost notices share the sequence
    got = dec.feed(encode_ball_lost(7, 0.0) + encode_ball_lost(8, 0.0) + raw_measurement(8))
    assert [(type(m), m.seq) for m in got] == [(BallLost, 8)]
    assert dec.stats.duplicate == 4


def test_decoder_dropped_message_does_not_advance_seq() -> None:
    dec = MessageDecoder()
    got = dec.feed(raw_measurement(5, quality=2.0) + raw_measurement(5) + raw_measurement(4))
    assert seqs(got) == [5]
    assert dec.stats.bad_quality == 1 and dec.stats.out_of_order == 1


def test_decoder_clock_called_once_per_feed_with_messages() -> None:
    calls = []

    def clock() -> float:
        calls.append(None)
        return float(len(calls))

    dec = MessageDecoder(clock=clock)
    assert dec.feed(b"garbage") == []
    assert calls == []
    got = dec.feed(encode_measurement(meas(1)) + encode_measurement(meas(2)))
    got += dec.feed(encode_measurement(meas(3)))
    assert [m.t_arrival for m in got] == [1.0, 1.0, 2.0]


@settings(max_examples=150, deadline=None)
@given(
    garbage=st.binary(max_size=300),
    cuts=st.lists(st.integers(min_value=0, max_value=400), max_size=6),
)
def test_decoder_never_raises_and_recovers(garbage: bytes, cuts: list[int]) -> None:
    garbage = garbage.replace(MAGIC, b"XXXX")
    data = garbage + encode_measurement(meas(1)) + garbage + encode_measurement(meas(2))
    dec = MessageDecoder()
    got = []
    start = 0
    for cut in [*sorted(c for c in cuts if c <= len(data)), len(data)]:
        got += dec.feed(data[start:cut])
        start = cut
    # garbage can swallow a message only by containing a magic
    assert seqs(got) == [1, 2]
    assert dec.stats.bytes_received == len(data)
    assert dec.pending == 0


@settings(max_examples=150, deadline=None)
@given(data=st.binary(max_size=600))
def test_decoder_total_on_arbitrary_bytes(data: bytes) -> None:
    dec = MessageDecoder()
    for m in dec.feed(MAGIC + data):
        assert isinstance(m, BallMeasurement | Heartbeat | BallLost)
    dec.finish()
    assert dec.pending == 0


# --------------------------------------------------------------------------------------------
# Sockets


def test_round_trip_over_tcp() -> None:
    n = 300
    sent = [meas(i, quality=(i % 5) / 4) for i in range(n)]
    with MeasurementReceiver(port=0, clock=fixed_clock(1000.0), time_offset=-990.5) as rx:
        assert rx.port > 0
        with MeasurementSender("127.0.0.1", rx.port) as tx:
            tx.connect(timeout=TIMEOUT)
            assert tx.connected
            for m in sent:
                tx.send(m)
            got = []
            deadline = time.monotonic() + TIMEOUT
            while len(got) < n and time.monotonic() < deadline:
                got += rx.wait_for(n - len(got), timeout=0.1)
        assert tx.messages_sent == n
        stats = rx.stats
    assert len(got) == n
    for a, b in zip(sent, got, strict=True):
        assert b.seq == a.seq
        assert b.t_capture == a.t_capture
        assert np.array_equal(b.position, a.position)
        assert b.quality == a.quality
        assert b.t_arrival == 9.5
    assert stats.measurements == n and stats.dropped == 0 and stats.connections == 1
    assert stats.bytes_received == len(HELLO) + n * 56


def test_receiver_time_offset_can_be_changed_while_running() -> None:
    with MeasurementReceiver(clock=fixed_clock(10.0)) as rx, MeasurementSender(port=rx.port) as tx:
        tx.connect(TIMEOUT)
        tx.send(meas(1))
        assert [m.t_arrival for m in rx.wait_for(1, TIMEOUT)] == [10.0]
        rx.time_offset = -4.0
        tx.send(meas(2))
        assert [m.t_arrival for m in rx.wait_for(1, TIMEOUT)] == [6.0]
        assert rx.last_arrival == 6.0


def test_receiver_survives_malformed_input_and_accepts_a_new_connection() -> None:
    with MeasurementReceiver() as rx:
        client = raw_client(rx.port)
        assert rx.wait_connected(TIMEOUT)
        assert not rx.connection_lost
        client.sendall(
            b"hello"
            + encode_measurement(meas(1))
            + HEADER.pack(MAGIC, PROTOCOL_VERSION, 42, 3)
            + b"abc"
            + raw_measurement(2, position=(math.nan, 0.0, 0.0))
            + HEADER.pack(MAGIC, PROTOCOL_VERSION, KIND_MEASUREMENT, 60_000)
            + encode_measurement(meas(3))
            + encode_measurement(meas(3))
            + encode_measurement(meas(4))[:20]
        )
        client.close()
        assert rx.wait_connection_lost(TIMEOUT)
        assert wait_until(lambda: not rx.connected)
        assert seqs(rx.poll()) == [1, 3]
        s = rx.stats
        # "hello", then the rest of the two headers that lost their magic (4 + "abc", 4)
        assert (s.bad_magic, s.garbage_bytes) == (3, 5 + 7 + 4)
        dropped = (s.bad_mac, s.non_finite, s.oversized, s.duplicate, s.truncated)
        assert dropped == (1, 1, 1, 1, 1)
        assert s.dropped == 5 and s.measurements == 2
        assert (s.connections, s.disconnects, s.errors) == (1, 1, 0)

        # The tracker restarts: seq starts again from 0 on the new connection.
        with MeasurementSender(port=rx.port) as tx:
            tx.connect(TIMEOUT)
            assert rx.wait_connected(TIMEOUT)
            assert rx.connection_lost  # latched until acknowledged
            rx.clear_connection_lost()
            for i in range(3):
                tx.send(meas(i))
            assert seqs(rx.wait_for(3, TIMEOUT)) == [0, 1, 2]
            assert not rx.connection_lost
        assert rx.wait_connection_lost(TIMEOUT)
        s = rx.stats
        assert (s.connections, s.disconnects, s.measurements, s.dropped) == (2, 2, 5, 5)


def test_receiver_counts_a_reset_connection_as_an_error() -> None:
    with MeasurementReceiver() as rx:
        client = raw_client(rx.port)
        assert rx.wait_connected(TIMEOUT)
        client.sendall(encode_measurement(meas(1)))
        assert len(rx.wait_for(1, TIMEOUT)) == 1
        # SO_LINGER 0: close() sends a RST instead of a FIN
        client.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        client.close()
        assert rx.wait_connection_lost(TIMEOUT)
        assert wait_until(lambda: rx.stats.disconnects == 1)
        assert rx.stats.errors == 1


def test_new_connection_replaces_a_silent_one() -> None:
    with MeasurementReceiver(takeover_after=0.2) as rx:
        first = raw_client(rx.port)
        assert rx.wait_connected(TIMEOUT)
        first.sendall(encode_measurement(meas(10)))
        assert seqs(rx.wait_for(1, TIMEOUT)) == [10]
        time.sleep(0.3)  # the first peer falls silent: a restarted tracker may take over
        with MeasurementSender(port=rx.port) as tx:
            tx.connect(TIMEOUT)
            assert rx.wait_connection_lost(TIMEOUT)
            first.settimeout(TIMEOUT)
            assert first.recv(1) == b""  # the receiver closed the old connection
            first.close()
            tx.send(meas(0))  # new connection, new sequence
            assert seqs(rx.wait_for(1, TIMEOUT)) == [0]
            assert rx.connected
            s = rx.stats
            assert (s.connections, s.disconnects, s.out_of_order) == (2, 1, 0)


def test_a_stranger_cannot_evict_a_live_tracker() -> None:
    with MeasurementReceiver(takeover_after=5.0) as rx, MeasurementSender(port=rx.port) as tx:
        tx.connect(TIMEOUT)
        tx.send(meas(1))
        assert seqs(rx.wait_for(1, TIMEOUT)) == [1]
        stranger = raw_client(rx.port)  # a second tracker, authenticated: refused
        assert wait_until(lambda: rx.stats.refused == 1)
        stranger.settimeout(TIMEOUT)
        assert stranger.recv(1) == b""
        stranger.close()
        tx.send(meas(2))  # the tracker's connection is untouched
        assert seqs(rx.wait_for(1, TIMEOUT)) == [2]
        assert not rx.connection_lost and rx.stats.connections == 1


def test_a_silent_peer_is_reported_lost() -> None:
    with MeasurementReceiver(idle_timeout=0.3) as rx, MeasurementSender(port=rx.port) as tx:
        tx.connect(TIMEOUT)
        tx.send(meas(1))
        assert seqs(rx.wait_for(1, TIMEOUT)) == [1]
        assert rx.wait_connection_lost(2.0)  # nothing for 0.3 s: a hung tracker
        assert rx.stats.idle_timeouts == 1 and rx.connected


def test_heartbeat_and_ball_lost_over_tcp() -> None:
    with MeasurementReceiver(clock=fixed_clock(5.0)) as rx, MeasurementSender(port=rx.port) as tx:
        assert rx.last_heartbeat is None and rx.last_arrival is None
        tx.connect(TIMEOUT)
        tx.send_heartbeat(12.5)
        assert wait_until(lambda: rx.stats.heartbeats == 1)
        assert rx.last_heartbeat == Heartbeat(t_sent=12.5, t_arrival=5.0)
        assert rx.last_arrival == 5.0
        assert rx.poll() == []  # heartbeats are not measurements
        tx.send(meas(1))
        tx.send_ball_lost(2, 0.02)
        tx.send_heartbeat()
        assert wait_until(lambda: rx.stats.heartbeats == 2)
        assert seqs(rx.poll()) == [1]
        assert rx.poll_ball_lost() == [BallLost(seq=2, t_capture=0.02, t_arrival=5.0)]
        assert rx.poll_ball_lost() == []
        s = rx.stats
        assert (s.measurements, s.heartbeats, s.ball_lost, s.messages) == (1, 2, 1, 4)


def test_queue_is_bounded_and_overflow_counted() -> None:
    with MeasurementReceiver(max_queue=5) as rx, MeasurementSender(port=rx.port) as tx:
        tx.connect(TIMEOUT)
        for i in range(12):
            tx.send(meas(i))
        assert wait_until(lambda: rx.stats.measurements == 12)
        assert seqs(rx.poll()) == [7, 8, 9, 10, 11]  # the oldest were discarded
        assert rx.stats.queue_overflow == 7
        assert rx.poll() == []


def test_stop_is_prompt_while_connected() -> None:
    rx = MeasurementReceiver()
    rx.start()
    client = raw_client(rx.port)
    assert rx.wait_connected(TIMEOUT)
    client.sendall(encode_measurement(meas(1))[:10])  # mid-message
    assert wait_until(lambda: rx.stats.bytes_received == len(HELLO) + 10)
    t0 = time.monotonic()
    rx.stop()
    assert time.monotonic() - t0 < 0.5
    assert not any(t.name == MeasurementReceiver.THREAD_NAME for t in threading.enumerate())
    assert not rx.connected
    assert not rx.connection_lost  # our own stop is not a lost connection
    assert rx.stats.disconnects == 0
    client.settimeout(TIMEOUT)
    assert client.recv(1) == b""  # the receiver closed its end
    client.close()
    rx.stop()  # idempotent
    with pytest.raises(OSError):
        raw_client(rx.port).close()  # nothing listens any more


def test_sender_errors() -> None:
    tx = MeasurementSender(port=1)
    with pytest.raises(ConnectionError):
        tx.send(meas(1))
    with MeasurementReceiver() as rx:
        port = rx.port
    with pytest.raises(OSError):
        MeasurementSender(port=port).connect(timeout=TIMEOUT)


def test_receiver_rejects_double_start_and_bad_queue() -> None:
    with pytest.raises(ValueError, match="max_queue"):
        MeasurementReceiver(max_queue=0)
    with MeasurementReceiver() as rx, pytest.raises(RuntimeError):
        rx.start()


def test_from_config() -> None:
    cfg = PerceptionConfig(link_host="127.0.0.1", link_port=0)
    with MeasurementReceiver.from_config(cfg, clock=fixed_clock(2.0)) as rx:
        assert rx.host == "127.0.0.1" and rx.port > 0
        tx = MeasurementSender.from_config(cfg)
        assert (tx.host, tx.port) == ("127.0.0.1", 0)
        tx.port = rx.port
        with tx:
            tx.connect(TIMEOUT)
            tx.send(meas(3))
            assert [m.t_arrival for m in rx.wait_for(1, TIMEOUT)] == [2.0]


# --------------------------------------------------------------------------------------------
# Hardening: fuzzing, strangers, slow-loris


def _fuzz(rng: np.random.Generator, k: int) -> bytes:
    """One fuzzed "message": garbage of one of several kinds (none carries a valid MAC)."""
    kind = int(rng.integers(7))
    if kind == 0:  # random bytes
        return rng.bytes(int(rng.integers(1, 80)))
    if kind == 1:  # a tracker message with 1-3 bytes changed (header, payload or MAC)
        data = bytearray(encode_measurement(meas(k)))
        for i in rng.choice(len(data), size=int(rng.integers(1, 4)), replace=False):
            data[i] ^= int(rng.integers(1, 256))
        return bytes(data)
    if kind == 2:  # a tracker message cut short
        data = encode_measurement(meas(k))
        return data[: int(rng.integers(1, len(data)))]
    if kind == 3:  # an oversized length field
        length = int(rng.integers(MAX_PAYLOAD_LENGTH + 1, 65536))
        return HEADER.pack(MAGIC, PROTOCOL_VERSION, int(rng.integers(256)), length)
    if kind == 4:  # a plausible length (any kind or version) over random bytes
        length = int(rng.integers(0, MAX_PAYLOAD_LENGTH + 1))
        header = HEADER.pack(MAGIC, int(rng.integers(4)), int(rng.integers(8)), length)
        return header + rng.bytes(int(rng.integers(0, length + 20)))
    if kind == 5:  # a well-formed message under another token, with a seq far ahead
        return encode_measurement(meas(k + 10**6), token="a stranger's")
    return MAGIC * int(rng.integers(1, 4))  # bare magics


def _fuzzed_stream(n: int, seed: int = 16) -> tuple[bytes, list[int], int]:
    """``n`` fuzzed messages, each followed by a valid tracker message (a measurement, or every
    fifth time a heartbeat); returns the stream, the measurement seqs and the heartbeats."""
    rng = np.random.default_rng(seed)
    parts, sent, beats = [], [], 0
    for k in range(n):
        parts.append(_fuzz(rng, k))
        if k % 5 == 4:
            parts.append(encode_heartbeat(float(k)))
            beats += 1
        else:
            parts.append(encode_measurement(meas(k)))
            sent.append(k)
    return b"".join(parts), sent, beats


def test_ten_thousand_fuzzed_messages_leave_the_trackers_messages_intact() -> None:
    data, sent, beats = _fuzzed_stream(10_000)
    rng = np.random.default_rng(7)
    dec = MessageDecoder()
    got: list = []
    i = 0
    while i < len(data):  # in chunks of random sizes, down to single bytes
        n = int(rng.integers(1, 3000))
        got += dec.feed(data[i : i + n])
        i += n
    assert seqs([m for m in got if isinstance(m, BallMeasurement)]) == sent
    assert sum(isinstance(m, Heartbeat) for m in got) == beats
    s = dec.stats
    assert s.measurements == len(sent) and s.heartbeats == beats
    assert s.bad_mac > 1000 and s.oversized > 1000 and s.garbage_bytes > 100_000
    assert s.out_of_order == 0 and s.duplicate == 0  # no forged seq got through
    assert dec.pending <= HEADER.size + MAX_PAYLOAD_LENGTH + MAC_SIZE


def test_ten_thousand_fuzzed_messages_over_tcp() -> None:
    data, sent, beats = _fuzzed_stream(10_000, seed=17)
    with MeasurementReceiver(max_queue=len(sent) + 1) as rx:
        client = raw_client(rx.port)
        assert rx.wait_connected(TIMEOUT)
        for i in range(0, len(data), 4096):
            client.sendall(data[i : i + 4096])
        assert rx.wait_bytes(len(HELLO) + len(data), 10.0)  # all decoded and delivered
        got = rx.poll()
        client.close()
        s = rx.stats
    assert seqs(got) == sent
    assert s.heartbeats == beats and s.connections == 1 and s.out_of_order == 0


def test_slow_loris_stranger_cannot_block_the_tracker() -> None:
    """A stray client trickling one garbage byte at a time: it is closed after the hello
    timeout, it never counted as a tracker, and the tracker connects meanwhile."""
    with MeasurementReceiver(hello_timeout=0.3, takeover_after=0.2) as rx:
        loris = raw_client(rx.port, hello=None)
        stop = threading.Event()

        def trickle() -> None:
            with contextlib.suppress(OSError):
                while not stop.is_set():
                    loris.send(b"\x00")
                    time.sleep(0.05)

        thread = threading.Thread(target=trickle, daemon=True)
        thread.start()
        time.sleep(0.1)
        with MeasurementSender(port=rx.port) as tx:  # the tracker, while the loris trickles
            tx.connect(TIMEOUT)
            assert rx.wait_connected(TIMEOUT)
            for i in range(20):
                tx.send(meas(i))
                time.sleep(0.02)
            assert seqs(rx.wait_for(20, TIMEOUT)) == list(range(20))
            assert wait_until(lambda: rx.stats.auth_timeouts == 1)
            loris.settimeout(TIMEOUT)
            with contextlib.suppress(OSError):
                assert loris.recv(1) == b""  # closed by the receiver
            stop.set()
            thread.join(TIMEOUT)
            loris.close()
            s = rx.stats
            assert s.connections == 1 and not rx.connection_lost
            assert s.garbage_bytes == 0 and s.stranger_bytes > 0  # its bytes are not the tracker's


def test_garbage_does_not_keep_a_dead_tracker_alive() -> None:
    """An admitted peer that sends only garbage is lost after the idle timeout, and a
    restarted tracker takes over although the garbage keeps coming."""
    with MeasurementReceiver(idle_timeout=0.3, takeover_after=0.2) as rx:
        zombie = raw_client(rx.port)
        assert rx.wait_connected(TIMEOUT)
        zombie.sendall(encode_measurement(meas(1)))
        assert seqs(rx.wait_for(1, TIMEOUT)) == [1]
        deadline = time.monotonic() + 0.6
        while time.monotonic() < deadline:  # one garbage byte every 50 ms, and a bad message
            zombie.sendall(b"\xff")
            bad = raw_measurement(99)
            zombie.sendall(bad[:-1] + bytes([bad[-1] ^ 1]))  # its MAC broken
            time.sleep(0.05)
        assert rx.connection_lost and rx.stats.idle_timeouts == 1
        assert rx.lost_at is not None
        with MeasurementSender(port=rx.port) as tx:
            tx.connect(TIMEOUT)
            tx.send(meas(0))
            assert seqs(rx.wait_for(1, TIMEOUT)) == [0]
            s = rx.stats
            assert (s.connections, s.disconnects, s.refused) == (2, 1, 0)
        zombie.close()


@pytest.mark.parametrize(
    "opening",
    [
        encode_hello("wrong token"),  # fails its MAC
        frame_message(KIND_HELLO, token_digest("wrong token")),  # our MAC, a wrong digest
        encode_measurement(meas(1)),  # a message before the hello
        b"",  # nothing, then goes away
    ],
    ids=["wrong-token", "wrong-digest", "no-hello", "silent"],
)
def test_a_stranger_without_the_token_is_rejected_and_the_tracker_undisturbed(
    opening: bytes,
) -> None:
    with MeasurementReceiver(hello_timeout=5.0) as rx, MeasurementSender(port=rx.port) as tx:
        tx.connect(TIMEOUT)
        tx.send(meas(1))
        assert seqs(rx.wait_for(1, TIMEOUT)) == [1]
        stranger = raw_client(rx.port, hello=None)
        stranger.sendall(opening + encode_measurement(meas(50)))
        if not opening:
            stranger.close()
        assert wait_until(lambda: rx.stats.auth_failures == 1)
        if opening:
            stranger.settimeout(TIMEOUT)
            with contextlib.suppress(OSError):
                assert stranger.recv(1) == b""
            stranger.close()
        tx.send(meas(2))
        assert seqs(rx.wait_for(1, TIMEOUT)) == [2]  # never 50
        s = rx.stats
        assert (s.connections, s.measurements) == (1, 2) and not rx.connection_lost


def test_the_token_is_the_receivers() -> None:
    with MeasurementReceiver(token="s3cret", hello_timeout=0.3) as rx:
        with MeasurementSender(port=rx.port) as tx:  # the default token
            tx.connect(TIMEOUT)
            assert wait_until(lambda: rx.stats.auth_failures == 1)
            assert not rx.connected
        with MeasurementSender(port=rx.port, token="s3cret") as tx:
            tx.connect(TIMEOUT)
            tx.send(meas(1))
            assert seqs(rx.wait_for(1, TIMEOUT)) == [1]


def test_many_strangers_cannot_fill_the_receiver() -> None:
    with MeasurementReceiver(max_pending=4, hello_timeout=5.0) as rx:
        strangers = [raw_client(rx.port, hello=None) for _ in range(10)]
        assert wait_until(lambda: rx.stats.refused == 6)  # the oldest waiting were evicted
        assert rx.pending == 4
        with MeasurementSender(port=rx.port) as tx:
            tx.connect(TIMEOUT)
            tx.send(meas(1))
            assert seqs(rx.wait_for(1, TIMEOUT)) == [1]
        for stranger in strangers:
            stranger.close()
