"""Settle time: the definition on synthetic logs (a ball that rolls then rests, never rests,
rests too briefly, leaves the plate and comes back), the episode runner stopping on it, the
``catching.max_duration`` check, and the campaign summary's figures."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.config import CatchingConfig, ConfigError, ScenarioConfig, config_from_dict, replace
from ballcatch.evaluation.summary import summarize
from ballcatch.sim.episode import LOG_COLUMNS, _finished, run_episode
from ballcatch.sim.judge import judge, lies_on_plate, settle_time
from ballcatch.sim.throws import DEFAULT_THROWS

COL = {name: i for i, name in enumerate(LOG_COLUMNS)}
DT = 0.001  # s, one row per control period at 1 kHz


def _log(n: int = 3001, land: float = 0.5) -> np.ndarray:
    """A ball in the air (30 cm above the plate) until ``land`` s, then lying on it at rest at
    the plate's centre."""
    log = np.zeros((n, len(LOG_COLUMNS)))
    t = np.arange(n) * DT
    log[:, COL["t"]] = t
    log[t < land, COL["ball_gap"]] = 0.3
    log[t < land, COL["relative_speed"]] = 3.0
    return log


def _roll(log: np.ndarray, start: float, stop: float, speed: float, towards: float = 0.0):
    """The ball rolls along the plate's x at ``speed`` (m/s) from ``start`` to ``stop`` s,
    ending at x = ``towards`` (m), and lies there afterwards."""
    t = log[:, COL["t"]]
    rolling = (t >= start) & (t < stop)
    log[rolling, COL["relative_speed"]] = speed
    log[rolling, COL["ball_px"]] = towards + speed * (stop - t[rolling])
    log[t >= stop, COL["ball_px"]] = towards


def test_a_ball_that_rolls_then_rests_settles_when_it_stops(robot):
    log = _log()
    _roll(log, 0.5, 1.7, 0.05, towards=0.03)  # 6 cm in 1.2 s, then at rest 3 cm off centre
    assert settle_time(log) == pytest.approx(1.2, abs=1.5 * DT)
    outcome = judge(log, robot.joint_limits, declined=False)
    assert outcome.name == "caught"
    assert outcome.details["settle_time_s"] == settle_time(log)
    # the thresholds are parameters: a looser speed counts the rolling ball as settled on
    # landing, once it is within the radius of its final position (2 cm: from 1.3 s)
    assert settle_time(log, settle_speed=0.1) == pytest.approx(0.8, abs=1.5 * DT)
    assert settle_time(log, settle_speed=0.1, settle_radius=0.1) == pytest.approx(0.0)


def test_a_ball_creeping_slowly_settles_once_within_2_cm_of_where_it_ends():
    log = _log(5001)
    _roll(log, 0.5, 3.5, 0.008)  # below 1 cm/s throughout, 2.4 cm in all
    assert settle_time(log) == pytest.approx(1.0 - 0.5, abs=1.5 * DT)


def test_a_ball_that_never_rests_has_no_settle_time(robot):
    log = _log()
    _roll(log, 0.5, 3.1, 0.02)  # still rolling at 2 cm/s at the end
    assert settle_time(log) is None
    outcome = judge(log, robot.joint_limits, declined=False)
    assert outcome.name == "caught"  # at rest by the judge's 5 cm/s, not settled at 1 cm/s
    assert outcome.details["settle_time_s"] is None
    fallen = _log()
    fallen[2000:, COL["ball_gap"]] = -0.5  # fell off the plate, at rest on the floor
    assert settle_time(fallen) is None


def test_a_ball_at_rest_for_less_than_half_a_second_at_the_end_has_no_settle_time():
    log = _log()
    _roll(log, 0.5, 2.6, 0.05)  # at rest from 2.6 s: 0.4 s before the end
    assert settle_time(log) is None
    log = _log()
    _roll(log, 0.5, 2.45, 0.05)  # 0.55 s before the end
    assert settle_time(log) == pytest.approx(1.95, abs=1.5 * DT)
    assert settle_time(log, hold=0.6) is None


def test_the_contact_that_counts_is_the_final_run_on_the_plate():
    log = _log()
    t = log[:, COL["t"]]
    hop = (t >= 1.0) & (t < 1.3)  # off the plate from 1.0 s to 1.3 s
    log[hop, COL["ball_gap"]] = 0.05
    log[hop, COL["relative_speed"]] = 0.5
    _roll(log, 1.3, 1.8, 0.05)
    assert settle_time(log) == pytest.approx(1.8 - 1.3, abs=1.5 * DT)
    # off the plate's rim instead of above it: the same
    log[hop, COL["ball_gap"]] = 0.0
    log[hop, COL["ball_offset"]] = 0.2
    assert settle_time(log) == pytest.approx(0.5, abs=1.5 * DT)


def test_the_runner_goes_on_only_while_the_ball_lies_on_the_plate_unsettled():
    log = _log()
    assert _finished(log)  # settled
    _roll(log, 0.5, 3.1, 0.02)
    assert not _finished(log)  # lies, still rolling
    log[-1, COL["ball_gap"]] = -0.5
    assert _finished(log)  # not on the plate: more time would not help


def test_an_episode_runs_past_duration_until_the_ball_settles(lut_table):
    def episode(duration: float, max_duration: float):
        cfg = ScenarioConfig()
        catching = replace(cfg.catching, duration=duration, max_duration=max_duration)
        cfg = replace(cfg, catching=catching)
        return run_episode(cfg, DEFAULT_THROWS["lob"], seed=0, table=lut_table)

    full = episode(6.0, 6.0)  # a fixed 6 s
    t = full.log[:, COL["t"]]
    # a duration at which the ball lies on the plate but has not settled (whatever the
    # balancing then does: it stops at the first row that settles it, or at 6 s)
    lies = lies_on_plate(full.log)
    unsettled = [k for k in np.flatnonzero(lies & (t >= 1.0)) if not _finished(full.log[: k + 1])]
    assert unsettled, "the lob never lay on the plate unsettled"
    final = np.flatnonzero(~lies)[-1] + 1 if lies[-1] else len(t)  # its final run on the plate
    k = start = next((k for k in unsettled if k >= final), unsettled[0])
    while k + 1 < len(t) and not _finished(full.log[: k + 1]):
        k += 1
    short = episode(float(t[start]), 6.0)
    r = short.result
    assert k > start and r.details["duration_s"] == pytest.approx(t[k])
    np.testing.assert_array_equal(short.log, full.log[: k + 1])
    assert r.settle_time_s == r.details["settle_time_s"] == settle_time(short.log)
    assert short.log.shape[1] == len(LOG_COLUMNS)


def test_max_duration_below_duration_is_refused_with_the_field_named():
    with pytest.raises(ConfigError, match=r"catching\.max_duration: must be >= catching\.dur"):
        CatchingConfig(duration=3.0, max_duration=2.0)
    with pytest.raises(ConfigError) as info:
        config_from_dict({"catching": {"duration": 7.0}})  # above the default 6 s
    assert info.value.field_path == "catching.max_duration"
    assert CatchingConfig(duration=4.0, max_duration=4.0).max_duration == 4.0


def test_the_summary_gives_the_settle_times_of_the_caught_episodes():
    def record(i, outcome, settle="missing"):
        result = {"outcome": outcome, "strategy": "moving", "details": {}}
        if settle != "missing":
            result["settle_time_s"] = settle
        return {"index": i, "throw": {}, "result": result}

    records = [
        record(0, "caught", 0.5),
        record(1, "caught", 2.0),
        record(2, "caught", 1.0),
        record(3, "caught", 1.5),
        record(4, "caught", None),  # caught, never settled
        record(5, "caught"),  # a result written before the field
        record(6, "dropped", 0.1),  # not caught: not counted
    ]
    s = summarize(records)["settle_time_s"]
    assert (s["n"], s["caught_unsettled"]) == (4, 2)
    assert s["median"] == pytest.approx(1.25)
    assert s["p95"] == pytest.approx(1.925)  # numpy's linear interpolation
    assert s["max"] == pytest.approx(2.0)
    old = summarize([record(0, "caught"), record(1, "missed")])["settle_time_s"]
    assert old["n"] == 0 and old["median"] is None and old["caught_unsettled"] == 1
