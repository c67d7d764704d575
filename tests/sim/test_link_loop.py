"""The tracker link in the episode's loop (`ballcatch catch --link`): the controller gets its
measurements through the wire, a lost link reaches `Catcher.on_link_lost` (the safety supervisor
trips and its protective stop brings the arm to rest), and garbage on the wire changes
nothing."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ballcatch.cli import main
from ballcatch.config import ScenarioConfig, replace
from ballcatch.perception.link import encode_measurement
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.sim.episode import LOG_COLUMNS, run_episode
from ballcatch.sim.link_loop import LinkFaults
from ballcatch.sim.throws import DEFAULT_THROWS

Q_REF = [LOG_COLUMNS.index(f"q_ref{i}") for i in range(1, 7)]
Q = [LOG_COLUMNS.index(f"q{i}") for i in range(1, 7)]


@pytest.fixture(scope="module")
def short():
    """The default scenario cut to 0.6 s (the toss's first plan is made at 0.1 s)."""
    cfg = ScenarioConfig()
    return replace(cfg, catching=replace(cfg.catching, duration=0.6, max_duration=0.6))


def _episode(cfg, table, **kwargs):
    toss = DEFAULT_THROWS["toss"]
    return run_episode(cfg, toss, seed=0, perception="projected", table=table, **kwargs)


def test_catch_with_the_link_catches_the_default_toss(
    tmp_path, lut_table, lut_cache, monkeypatch, capsys
):
    monkeypatch.setenv("BALLCATCH_CACHE", str(lut_cache))  # the session's table
    out = tmp_path / "toss"
    args = ["catch", "--default", "toss", "--perception", "projected", "--link", "--out", str(out)]
    assert main([*args, "--seed", "0"]) == 0
    assert "link:" in capsys.readouterr().out
    result = json.loads((out / "result.json").read_text())
    assert result["outcome"] == "caught"
    link = result["link"]
    assert link["transport"] == "tcp" and not link["lost"]
    assert link["frames"] > 300 and link["messages"] == link["frames"]  # one per frame
    assert link["bytes"] > 56 * link["frames"] and link["garbage_bytes"] == 0
    assert link["stats"]["hellos"] == 1 and link["stats"]["connections"] == 1


def _garble(seq: int, t_capture: float, data: bytes) -> bytes:
    """Garbage around every frame's message: noise, a forged message under another token with
    a seq far ahead, and a copy of the message cut short."""
    noise = np.random.default_rng(seq).bytes(37)
    forged = encode_measurement(
        BallMeasurement(seq + 10**6, t_capture, 0.0, np.zeros(3), 1.0), token="not the token"
    )
    return noise + forged + data[:20] + data + b"BCA"


def _silent_after_0_2(seq: int, t_capture: float, data: bytes) -> bytes:
    return data if t_capture < 0.2 else b""


def test_the_wire_carries_the_measurements_exactly_and_garbage_changes_nothing(short, lut_table):
    direct = _episode(short, lut_table)
    clean = _episode(short, lut_table, link="inproc")
    garbled = _episode(short, lut_table, link="inproc", link_faults=LinkFaults(corrupt=_garble))
    # positions travel as f64 and the controller does not use the (f32) quality
    np.testing.assert_array_equal(clean.log, direct.log)
    np.testing.assert_array_equal(clean.measurements, direct.measurements)
    np.testing.assert_array_equal(garbled.log, direct.log)
    link = garbled.result.link
    assert link["garbage_bytes"] > 0 and link["stats"]["bad_mac"] >= link["frames"]
    assert link["measurements_delivered"] == clean.result.link["measurements_delivered"]
    assert not link["lost"] and garbled.catcher.link_lost_at is None


def _assert_stopped_from(episode, t_lost: float) -> None:
    """The link's loss tripped the safety supervisor at ``t_lost``: its protective stop (from
    the measured state of that period) brought the arm to rest within its limits and holds it
    there; it was following a plan before."""
    safety = episode.result.safety
    event, stop = safety["first_event"], safety["stop"]
    assert safety["tripped"] and (event["kind"], event["source"]) == ("link_lost", "link")
    assert event["t"] == pytest.approx(t_lost) and stop["t_start"] == pytest.approx(t_lost)
    assert stop["within_ranges"] and safety["violations"] == 0
    log, t = episode.log, episode.log[:, 0]
    held = log[t >= stop["t_rest"]]
    assert len(held) > 100
    np.testing.assert_array_equal(held[:, Q_REF], held[:1, Q_REF].repeat(len(held), 0))
    # the arm follows it to rest (within 15 mrad, though the ball may fall on it)
    settled = log[t >= stop["t_rest"] + 0.05]
    assert np.abs(settled[:, Q] - settled[:, Q_REF]).max() < 0.015
    before = log[(t > 0.1) & (t < t_lost)]
    assert np.ptp(before[:, Q_REF], axis=0).max() > 1e-3  # it was following a plan


def test_a_cut_tcp_link_reaches_the_catcher_and_the_arm_stops(short, lut_table):
    episode = _episode(short, lut_table, link="tcp", link_faults=LinkFaults(cut_at=0.2))
    t_lost = episode.catcher.link_lost_at
    assert t_lost is not None and 0.2 <= t_lost <= 0.2 + 1 / 150 + 1e-3  # at the cut's frame
    link = episode.result.link
    assert link["lost"] and link["controller_told_at"] == t_lost
    assert link["stats"]["disconnects"] == 1
    _assert_stopped_from(episode, t_lost)
    assert all(t < t_lost for t, *_ in episode.catcher.decisions)  # no planning after


def test_a_silent_link_is_lost_in_simulated_time(short, lut_table):
    faults = LinkFaults(corrupt=_silent_after_0_2)
    episode = _episode(short, lut_table, link="inproc", link_faults=faults)
    t_lost = episode.catcher.link_lost_at
    # the last message arrives at ~0.2 + latency; silent for 0.1 s after that
    assert t_lost is not None and 0.3 < t_lost < 0.35
    _assert_stopped_from(episode, t_lost)
