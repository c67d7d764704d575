"""The fault campaign: faults.json with its schema and a paired baseline, a run directory like a
campaign's (manifest, lock, records validated, a crash retried once), crashes recorded as
outcomes, the link kinds through the tracker link in the loop (garbage changes nothing; a lost
link trips the safety supervisor, whose protective stop brings the arm to rest), and the
command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ballcatch.cli import FAULT_KIND_NAMES, main
from ballcatch.config import ConfigError, ScenarioConfig, replace
from ballcatch.evaluation import fault_campaign
from ballcatch.evaluation.fault_campaign import fault_jobs, run_faults
from ballcatch.evaluation.runner import RunOptions
from ballcatch.sim.distributions import PAPER
from ballcatch.sim.episode import LOG_COLUMNS, run_episode
from ballcatch.sim.faults import FAULT_KINDS, Fault, FaultKind, draw_fault

ROW_KEYS = {"fault", "n", "caught", "crashes", "safety_violations", "safety_trips",
            "trips_by_kind", "outcomes"}  # fmt: skip
COL = {name: i for i, name in enumerate(LOG_COLUMNS)}


@pytest.fixture(scope="module")
def short_cfg():
    """1.5 s episodes: enough to plan and reach the ball, and cheap."""
    cfg = ScenarioConfig()
    return replace(cfg, catching=replace(cfg.catching, duration=1.5, max_duration=1.5))


def test_the_cli_knows_every_kind():
    assert FAULT_KIND_NAMES == FAULT_KINDS


def test_a_small_fault_campaign_writes_faults_json(tmp_path, short_cfg, lut_table, monkeypatch):
    monkeypatch.setattr(fault_campaign, "worker_table", lambda cfg: lut_table)
    kinds = ("none", "link_loss", "garbage_messages")
    out = tmp_path / "faults"
    three = RunOptions(seed=3, workers=1, progress=False)
    summary = run_faults(out, short_cfg, three, n=1, kinds=kinds)
    written = json.loads((out / "faults.json").read_text())
    assert written["rows"] == summary["rows"]
    assert [r["fault"] for r in written["rows"]] == list(kinds)
    for row in written["rows"]:
        assert ROW_KEYS <= set(row)
        assert row["n"] == 1 and row["crashes"] == 0 and row["safety_violations"] == 0
        assert sum(row["outcomes"].values()) == 1
    records = [json.loads(line) for line in (out / "fault_records.jsonl").read_text().splitlines()]
    assert {r["key"] for r in records} == {f"{k}/0" for k in kinds}
    assert all(len(r["job"]) == 16 and r["attempt"] == 1 for r in records)
    by_kind = {r["fault"]: r for r in records}
    assert by_kind["none"]["fault_record"] is None
    for kind, row in zip(kinds, written["rows"], strict=True):
        record = by_kind[kind]  # the episode's own judged counts and the supervisor's record
        assert set(record["safety_violations"]) == {"joint_range", "torque", "floor",
                                                    "keep_out", "total"}  # fmt: skip
        assert row["safety_trips"] == int(record["safety_tripped"])
        if record["safety_tripped"]:
            assert row["trips_by_kind"] == {record["safety_event"]["kind"]: 1}
    loss = by_kind["link_loss"]["fault_record"]
    assert loss["applied"]["transport"] == "inproc" and loss["applied"]["silent_frames"] > 0
    if loss["applied"]["link_lost_at"] is not None:  # a lost link trips the supervisor
        assert by_kind["link_loss"]["safety_event"]["kind"] == "link_lost"
    garbage = by_kind["garbage_messages"]
    assert garbage["fault_record"]["applied"]["garbage_bytes"] > 0
    assert garbage["outcome"] == by_kind["none"]["outcome"]  # skipped: nothing else changes
    assert garbage["fault_record"]["applied"]["link_lost_at"] is None
    assert "fault campaign" in (out / "report.html").read_text()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["kind"] == "faults" and manifest["seed"] == 3
    assert manifest["throws"]["name"] == "paper" and manifest["extent"]["kinds"] == list(kinds)
    assert (out / ".lock").exists()
    # a resume runs nothing again
    calls = []
    monkeypatch.setattr(fault_campaign, "run_fault_job", lambda job: calls.append(job) or {})
    again = run_faults(out, short_cfg, three, n=1, kinds=kinds)
    assert calls == [] and again["rows"] == summary["rows"]
    # another seed is another run: refused, nothing run or written
    before = (out / "fault_records.jsonl").read_text()
    with pytest.raises(ConfigError, match=r"holds another run \(manifest\.json: seed 3"):
        run_faults(out, short_cfg, RunOptions(seed=4, workers=1, progress=False), n=1, kinds=kinds)
    assert calls == [] and (out / "fault_records.jsonl").read_text() == before


def _fake_fault_job(job):
    """A stand-in for `run_fault_job`: a caught episode, or a crash the first time for
    ``ft_noise/1``."""
    CALLS.append(job.key)
    record = {"key": job.key, "fault": job.fault, "index": job.index}
    if job.key == "ft_noise/1" and job.key not in CRASHED:
        CRASHED.add(job.key)
        return {**record, "outcome": "error", "error": "RuntimeError: injected", "traceback": ""}
    return {**record, "outcome": "caught", "strategy": "direct", "safety_tripped": False,
            "safety_event": None, "fault_record": None, "t_b": 0.1, "t_c": 0.8,
            "safety_violations": {"joint_range": 0, "torque": 0, "floor": 0, "keep_out": 0,
                                  "total": 0}}  # fmt: skip


CALLS: list[str] = []
CRASHED: set[str] = set()


def test_the_run_directory_validates_records_and_retries_a_crash_once(tmp_path, monkeypatch):
    monkeypatch.setattr(fault_campaign, "run_fault_job", _fake_fault_job)
    CALLS.clear()
    CRASHED.clear()
    kinds = ("none", "ft_noise")
    options = RunOptions(seed=1, workers=1, progress=False)
    run = dict(options=options, n=2, kinds=kinds, report=False)
    first = run_faults(tmp_path, **run)
    assert sorted(CALLS) == ["ft_noise/0", "ft_noise/1", "none/0", "none/1"]
    assert first["rows"][1]["crashes"] == 1
    # a torn last line is cut off and run again; the crash is retried once
    path = tmp_path / "fault_records.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    torn = next(i for i, line in enumerate(lines) if '"none/0"' in line)
    path.write_text("".join(lines[:torn] + lines[torn + 1 :]) + lines[torn][:30])
    CALLS.clear()
    second = run_faults(tmp_path, **run)
    assert sorted(CALLS) == ["ft_noise/1", "none/0"]
    assert second["rows"][1]["crashes"] == 0 and second["rows"][1]["caught"] == 2
    records = [json.loads(line) for line in path.read_text().splitlines()]
    assert sorted(r["key"] for r in records) == ["ft_noise/0", "ft_noise/1", "none/0", "none/1"]
    assert {r["key"]: r["attempt"] for r in records}["ft_noise/1"] == 2
    # a bad record before the last line is an error naming the file and the line
    path.write_text('{"key": "none/0"}\n' + path.read_text())
    with pytest.raises(ConfigError, match=r"fault_records\.jsonl:1.*not a valid record"):
        run_faults(tmp_path, **run)


def test_the_same_throws_and_seeds_under_every_kind(short_cfg):
    jobs = fault_jobs(short_cfg, 2, 5, None, ("none", "occlusion"))
    by = {(j.fault, j.index): j for j in jobs}
    for i, throw in enumerate(PAPER.sample(2, 5)):
        assert by["none", i].throw == by["occlusion", i].throw == throw.to_dict()
        assert by["none", i].seed == by["occlusion", i].seed


def test_an_episode_that_raises_is_a_crash_with_its_text(tmp_path, short_cfg, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("injected crash")

    monkeypatch.setattr(fault_campaign, "run_episode", boom)
    monkeypatch.setattr(fault_campaign, "worker_table", lambda cfg: None)
    summary = run_faults(tmp_path, short_cfg, RunOptions(workers=1, progress=False), n=2,
                         kinds=("none", "ft_noise"), report=False)  # fmt: skip
    for row in summary["rows"]:
        assert row["crashes"] == 2 and row["outcomes"] == {"error": 2} and row["caught"] == 0
        assert row["catch_rate"] is None and "RuntimeError: injected crash" in row["errors"][0]


def _episode(cfg, table, fault):
    return run_episode(cfg, PAPER.sample(1, 0)[0], seed=1, table=table, faults=fault)


def test_garbage_messages_change_nothing_but_the_link_counters(short_cfg, lut_table):
    clean = _episode(short_cfg, lut_table, None)
    fault = draw_fault("garbage_messages", 1)
    garbled = _episode(short_cfg, lut_table, fault)
    # every real message through, the garbage skipped: the same episode, bit for bit
    np.testing.assert_array_equal(garbled.log, clean.log)
    np.testing.assert_array_equal(garbled.measurements, clean.measurements)
    link = garbled.result.link
    assert link["transport"] == "inproc" and not link["lost"] and link["silent_frames"] == 0
    stats = link["stats"]
    assert stats["measurements"] == link["frames"] and stats["garbage_bytes"] > 0
    for counter in ("unknown_kind", "unknown_version", "non_finite", "bad_length", "bad_mac"):
        assert stats[counter] > 0, counter
    assert stats["out_of_order"] + stats["duplicate"] > 0  # the replays
    applied = garbled.result.fault["applied"]
    assert applied["dropped_messages"] == stats["dropped"] and applied["link_lost_at"] is None
    assert garbled.result.safety["tripped"] is False


def _assert_stopped(episode, t_lost: float) -> None:
    """The supervisor tripped on the link at ``t_lost`` and its protective stop brought the
    arm to rest within its limits: no plan after, the stop's reference held."""
    r = episode.result
    safety = r.safety
    event, stop = safety["first_event"], safety["stop"]
    assert safety["tripped"] and (event["kind"], event["source"]) == ("link_lost", "link")
    assert event["t"] == pytest.approx(t_lost) and stop["t_start"] == pytest.approx(t_lost)
    assert stop["within_ranges"] and safety["violations"] == 0
    assert all(d[0] <= t_lost for d in episode.catcher.decisions)
    log, t = episode.log, episode.log[:, 0]
    held = t >= stop["t_rest"]
    q_ref = log[:, COL["q_ref1"] : COL["q_ref6"] + 1]
    assert held.sum() > 100 and np.ptp(q_ref[held], axis=0).max() == 0.0
    q = log[:, COL["q1"] : COL["q6"] + 1]
    speeds = np.abs(np.diff(q[-20:], axis=0)) / np.diff(t[-20:])[:, None]
    assert speeds.max() < 0.05


def test_a_link_cut_in_flight_trips_the_supervisor_and_the_arm_stops(short_cfg, lut_table):
    fault = Fault(FaultKind.LINK_LOSS, {"phase": "flight", "mode": "cut", "at": 0.3}, seed=1)
    episode = _episode(short_cfg, lut_table, fault)
    t_lost = episode.catcher.link_lost_at
    assert t_lost == pytest.approx(0.3, abs=1e-3)  # at the cut's frame, the next control period
    _assert_stopped(episode, t_lost)
    assert (episode.measurements[:, 0] < 0.3).all()  # nothing exposed after the cut got through
    applied = episode.result.fault["applied"]
    assert applied["link_lost_at"] == t_lost and applied["lost_before_catch"] is True
    assert applied["silent_frames"] > 100
    assert episode.result.outcome != "caught"  # stopped mid-flight: no catch, by design


def _silent(at: float, until: float) -> Fault:
    params = {"phase": "flight", "mode": "silent", "at": at, "until": until}
    return Fault(FaultKind.LINK_LOSS, params, seed=1)


def test_a_silent_link_is_lost_after_its_timeout_and_a_short_silence_is_not(short_cfg, lut_table):
    episode = _episode(short_cfg, lut_table, _silent(0.2, 0.5))
    t_lost = episode.catcher.link_lost_at
    # the last message arrives at ~0.2 + latency; silent for 0.1 s after that
    assert t_lost is not None and 0.3 < t_lost < 0.32
    _assert_stopped(episode, t_lost)
    arrivals = episode.measurements[:, 0]
    assert not ((arrivals >= 0.2) & (arrivals < 0.5)).any() and (arrivals >= 0.5).any()
    glitch = _episode(short_cfg, lut_table, _silent(0.2, 0.26))
    assert glitch.catcher.link_lost_at is None and not glitch.result.safety["tripped"]
    assert glitch.result.fault["applied"]["silent_frames"] == 9  # 60 ms of 150 Hz frames


def test_the_command_refuses_bad_counts(tmp_path, capsys):
    assert main(["faults", "--n", "0", "--out", str(tmp_path)]) == 2
    assert "--n" in capsys.readouterr().err
    assert main(["faults", "--n", "1", "--workers", "0", "--out", str(tmp_path)]) == 2
