"""The safety supervisor in episodes: a normal catch never trips it and it changes nothing
there; a lost link or measurements withheld mid-flight trip it, and its protective stop brings
the arm to rest within its limits; the record in result.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ballcatch.config import ScenarioConfig, replace
from ballcatch.control.catcher import Catcher
from ballcatch.evaluation.summary import failure_reason, summarize
from ballcatch.sim.episode import LOG_COLUMNS, run_episode
from ballcatch.sim.throws import DEFAULT_THROWS

COL = {name: i for i, name in enumerate(LOG_COLUMNS)}


def _short(cfg: ScenarioConfig, seconds: float = 1.2) -> ScenarioConfig:
    catching = replace(cfg.catching, duration=seconds, max_duration=seconds)
    return replace(cfg, catching=catching)


def test_a_normal_catch_never_trips_and_the_supervisor_changes_nothing(lut_table):
    # the default throw through its moving first contact, the catch and the first half second
    # of balancing (the default toss's whole episode is tests/robot/test_mount.py's golden one)
    cfg = _short(ScenarioConfig(), 1.6)
    episode = run_episode(cfg, DEFAULT_THROWS["throw"], seed=0, perception="projected",
                          table=lut_table)  # fmt: skip
    r = episode.result
    # caught early enough for half a second of balancing (t_c 0.895-0.905 s measured, as the
    # throw is or moved by up to 0.1 mm; the ball may hop on the plate once, so no longest
    # stretch on it is asked for)
    assert r.t_c is not None and r.t_c < 1.1
    safety = r.safety
    assert safety["enabled"] is True and safety["tripped"] is False
    assert safety["first_event"] is None and safety["stop"] is None
    assert set(safety["checks"].values()) == {0}
    assert safety["violations"] == 0 and r.details["safety_violations"] == 0
    assert "safety_trip" not in r.details
    from ballcatch.cli import _catch_summary

    assert "safety supervisor" not in _catch_summary("throw", r.to_dict(), Path("out"))
    json.dumps(r.to_dict())  # result.json can hold it
    # only watching gives the same episode, bit for bit: untripped, the supervisor passes
    # every torque through
    watched = replace(cfg, safety=replace(cfg.safety, enabled=False))
    again = run_episode(watched, DEFAULT_THROWS["throw"], seed=0, perception="projected",
                        table=lut_table)  # fmt: skip
    np.testing.assert_array_equal(episode.log, again.log)
    assert again.result.safety["enabled"] is False


class _LinkLost(Catcher):
    """The link reports ``connection_lost`` at 0.4 s, while the arm moves to the rebound."""

    t_lost = 0.4

    def control(self, sensors):
        if sensors.t >= self.t_lost and not self.safety.tripped:
            self.on_link_lost(sensors.t)
        return super().control(sensors)


class _Blind(Catcher):
    """No ball measurement reaches the controller after 0.3 s (the tracker died)."""

    def on_measurement(self, measurement):
        if measurement.t_arrival <= 0.3:
            super().on_measurement(measurement)


def _joint_speeds(log):
    q = log[:, COL["q1"] : COL["q6"] + 1]
    return np.abs(np.diff(q, axis=0)) / np.diff(log[:, 0])[:, None]


def _stopped(episode, robot):
    """The checks every protective stop must pass: the arm braked to rest within its limits
    and held there, the reference the stop's, no violation judged."""
    r = episode.result
    safety = r.safety
    stop = safety["stop"]
    assert safety["tripped"] is True and stop is not None and stop["within_ranges"]
    assert r.details["safety_trip"] == safety["first_event"]
    log = episode.log
    t = log[:, 0]
    q = log[:, COL["q1"] : COL["q6"] + 1]
    speeds = _joint_speeds(log)
    assert robot.within_joint_limits(q).all()
    assert np.all(speeds <= robot.velocity_limits)
    # decelerating: no joint speeds up while the stop brakes (beyond the tracking's noise)
    braking = (t[1:] >= stop["t_start"]) & (t[1:] <= stop["t_rest"])
    peak = speeds[braking][:5].max(axis=0)
    assert np.all(speeds[braking] <= peak + 0.2)
    # then held where it stopped: the reference at rest, the arm within 15 mrad of it though
    # the ball falls on the plate and the arm, and at rest at the end
    q_ref = log[:, COL["q_ref1"] : COL["q_ref6"] + 1]
    held = t >= stop["t_rest"]
    assert held.sum() > 500 and np.ptp(q_ref[held], axis=0).max() == 0.0
    settled = t >= stop["t_rest"] + 0.05
    assert np.abs(q - q_ref)[settled].max() < 0.015
    assert speeds[-20:].max() < 0.05
    assert safety["violations"] == 0
    assert np.all(np.asarray(stop["deceleration"]) <= ScenarioConfig().safety.stop_deceleration)
    json.dumps(r.to_dict())
    return r


def test_a_lost_link_trips_the_supervisor_and_stops_the_arm(lut_table, robot):
    episode = run_episode(_short(ScenarioConfig()), DEFAULT_THROWS["toss"], seed=3,
                          perception="projected", table=lut_table,
                          make_catcher=_LinkLost)  # fmt: skip
    r = _stopped(episode, robot)
    event = r.safety["first_event"]
    assert (event["kind"], event["source"], event["t"]) == ("link_lost", "link", 0.4)
    assert r.safety["checks"]["link_lost"] == 1
    assert r.safety["stop"]["t_start"] == pytest.approx(0.4)
    # it was moving fast when the link went
    t = episode.log[1:, 0]
    assert _joint_speeds(episode.log)[np.abs(t - 0.4) < 0.002].max() > 1.0
    # no plan after the trip, the first plan's rebound never met
    assert all(d[0] < 0.4 for d in episode.catcher.decisions)
    assert r.outcome != "caught"
    assert failure_reason(r.to_dict()).endswith("safety stop (link_lost)")
    # ballcatch catch says so
    from ballcatch.cli import _catch_summary

    text = _catch_summary("toss", r.to_dict(), Path("out"))
    assert "safety supervisor tripped: link_lost (link link) at 0.400 s" in text


def test_measurements_withheld_mid_flight_trip_the_supervisor(lut_table, robot):
    episode = run_episode(_short(ScenarioConfig()), DEFAULT_THROWS["toss"], seed=3,
                          perception="projected", table=lut_table, make_catcher=_Blind)  # fmt: skip
    r = _stopped(episode, robot)
    event = r.safety["first_event"]
    assert (event["kind"], event["quantity"]) == ("lost_measurements", "gap")
    assert event["value"] > 0.25 and event["limit"] == 0.25
    # the last measurement arrived within a frame (and its latency) of 0.3 s
    assert 0.3 + 0.25 - 0.01 < event["t"] <= 0.3 + 0.25 + 0.002
    summary = summarize([{"result": r.to_dict()}])
    assert summary["safety_trips"] == 1
    assert summary["episodes_with_safety_events"]["violations"] == 0


class _LinkLostWhileBalancing(Catcher):
    """The link reports ``connection_lost`` 0.5 s after the catching contact, once the ball
    lies on the plate (the default toss chatters on it until about 1.15 s)."""

    def control(self, sensors):
        plan = self.record.plan
        if (
            not self._link_lost
            and plan is not None
            and plan.t_c is not None
            and sensors.t >= plan.t_c + 0.5
            and self._ball_on_plate(sensors.t)
        ):
            self.on_link_lost(sensors.t)
        return super().control(sensors)


def test_a_link_lost_while_balancing_is_recorded_and_the_ball_kept(lut_table):
    # the balancing runs on the F/T sensor: stopping the arm under the ball would drop it
    episode = run_episode(ScenarioConfig(), DEFAULT_THROWS["toss"], seed=3, perception="projected",
                          table=lut_table, make_catcher=_LinkLostWhileBalancing)  # fmt: skip
    r = episode.result
    safety = r.safety
    assert safety["tripped"] is False and safety["stop"] is None
    assert safety["checks"]["link_lost"] == 1
    assert r.t_c + 0.5 <= safety["link_lost_at"] < r.t_c + 0.7
    assert episode.catcher.link_lost_at == safety["link_lost_at"]
    assert r.outcome == "caught" and safety["violations"] == 0
