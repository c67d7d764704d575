"""Campaigns: identical results whatever the backend and the number of workers, resume after an
interruption, crashes recorded, the summary's statistics; throw distributions and their files."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from ballcatch.config import ScenarioConfig, replace
from ballcatch.evaluation import campaign as campaign_module
from ballcatch.evaluation.campaign import MACHINE_FIELDS, run_campaign
from ballcatch.evaluation.runner import RunOptions
from ballcatch.evaluation.summary import failure_reason, summarize, wilson_interval
from ballcatch.sim.distributions import CLOSE, PAPER, ThrowDistribution, read_throws, write_throws
from ballcatch.sim.throws import Throw, ThrowError


@pytest.fixture(scope="module")
def short_cfg():
    """1.5 s episodes: enough to plan, catch or decline, and cheap."""
    cfg = ScenarioConfig()
    return replace(cfg, catching=replace(cfg.catching, duration=1.5))


def _records(path):
    records = {}
    for line in path.read_text().splitlines():
        record = json.loads(line)
        for key in MACHINE_FIELDS:
            record.get("result", {}).pop(key, None)
        records[record["index"]] = record
    return records


def test_results_are_identical_whatever_the_backend_and_the_workers(
    tmp_path, short_cfg, lut_table, lut_cache, ray_exclusive, monkeypatch
):
    monkeypatch.setenv("BALLCATCH_CACHE", str(lut_cache))
    out_of_reach = Throw(np.array([2.5, 2.5, 1.2]), np.array([0.0, -1.0, 3.0]))
    throws = CLOSE.sample(1, seed=5) + PAPER.sample(1, seed=5) + [out_of_reach]
    runs = {}
    first = tmp_path / "one_worker"
    run_campaign(first, short_cfg, RunOptions(seed=11, workers=1, progress=False), throws=throws)
    runs["one worker"] = _records(first / "results.jsonl")
    # the others resume a copy of that run cut to its first record: every other record is
    # computed on two workers or on Ray, and must be the one worker's
    kept = (first / "results.jsonl").read_text().splitlines(keepends=True)[:1]
    for name, kwargs in {
        "two workers": {"workers": 2},
        "ray": {"workers": 2, "backend": "ray"},
    }.items():
        out = tmp_path / name.replace(" ", "_")
        out.mkdir()
        (out / "manifest.json").write_text((first / "manifest.json").read_text())
        (out / "results.jsonl").write_text("".join(kept))
        run_campaign(out, short_cfg, RunOptions(seed=11, progress=False, **kwargs), throws=throws)
        runs[name] = _records(out / "results.jsonl")
    assert all("result" in r for r in runs["one worker"].values())
    assert runs["one worker"] == runs["two workers"] == runs["ray"]
    outcomes = {r["result"]["outcome"] for r in runs["one worker"].values()}
    assert "no_catch" in outcomes and len(outcomes) >= 2  # not all the same by construction


def test_an_interrupted_campaign_resumes_and_a_crash_is_recorded(
    tmp_path, brief_cfg, lut_table, monkeypatch
):
    monkeypatch.setattr(campaign_module, "_TABLE", lut_table)
    calls = []
    real = campaign_module.run_job
    monkeypatch.setattr(
        campaign_module, "run_job", lambda job: calls.append(job.index) or real(job)
    )
    bad = Throw(np.array([0.5, 2.5, 1.2]), np.array([0.0, -3.0, 2.0]), {"mass": -1.0})
    throws = [*PAPER.sample(2, seed=1), bad]
    out = tmp_path / "campaign"
    first = run_campaign(out, brief_cfg, RunOptions(workers=1, progress=False), throws=throws)
    assert calls == [0, 1, 2]
    assert first["n"] == 2 and first["errors"] == 1  # the crash is recorded, the rest goes on
    lines = (out / "results.jsonl").read_text().splitlines()
    assert "ball.mass" in json.loads(lines[2])["error"]
    # interrupt: the last line is torn, the one before lost
    (out / "results.jsonl").write_text(lines[0] + "\n" + lines[1][:20])
    calls.clear()
    second = run_campaign(out, brief_cfg, RunOptions(workers=1, progress=False), throws=throws)
    assert calls == [1, 2]  # only what was missing runs again
    assert second["n"] == first["n"] and second["outcomes"] == first["outcomes"]
    # the torn line was cut before appending: three whole records, none merged into another
    again = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert sorted(r["index"] for r in again) == [0, 1, 2]


def test_resume_refuses_the_records_of_another_run(tmp_path, brief_cfg, lut_table, monkeypatch,
                                                   capsys):  # fmt: skip
    """Records carry their job's digest: resuming with another seed, scenario or perception
    (or throws) is refused with one line naming the file, not silently reused."""
    from ballcatch.cli import main
    from ballcatch.config import ConfigError

    monkeypatch.setattr(campaign_module, "_TABLE", lut_table)
    monkeypatch.setattr(campaign_module, "_TABLE_ROBOT", "rx90b")
    throws = PAPER.sample(2, seed=1)
    out = tmp_path / "campaign"
    one = RunOptions(seed=1, workers=1, progress=False)
    run_campaign(out, brief_cfg, one, throws=throws)
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert all(len(r["job"]) == 16 for r in records)
    before = (out / "results.jsonl").read_text()
    other_cfg = replace(brief_cfg, seed=brief_cfg.seed + 1)
    for kwargs in (
        {"seed": 2},
        {"seed": 1, "perception": "synthetic"},
        {"seed": 1, "cfg": other_cfg},
    ):
        cfg = kwargs.pop("cfg", brief_cfg)
        with pytest.raises(ConfigError, match="another run"):
            run_campaign(out, cfg, RunOptions(workers=1, progress=False, **kwargs), throws=throws)
    with pytest.raises(ConfigError, match="record 0"):
        run_campaign(out, brief_cfg, one, throws=PAPER.sample(2, seed=9))
    assert (out / "results.jsonl").read_text() == before  # nothing appended
    # more throws of the same run resume: the first two are reused
    more = run_campaign(out, brief_cfg, one,
                        throws=PAPER.sample(2, seed=1) + CLOSE.sample(1, seed=3))  # fmt: skip
    assert more["n"] == 3
    # the command line says it in one line, exit 2 (here the manifest differs first:
    # tests/evaluation/test_run_directory.py)
    throws_file = tmp_path / "throws.jsonl"
    write_throws(throws, throws_file)
    args = ["campaign", "--throws", str(throws_file), "--out", str(out), "--seed", "7"]
    assert main([*args, "--workers", "1", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "manifest.json: seed 1 there, 7 now" in err[0]
    assert "another run" in err[0]


def test_a_record_without_a_job_digest_is_not_reused(tmp_path):
    from ballcatch.config import ConfigError
    from ballcatch.evaluation.campaign import Job
    from ballcatch.evaluation.runner import check_resume, job_digest

    job = Job(0, {"position": [0, 0, 1], "velocity": [0, 0, 0]}, {}, 5, None)
    check_resume(tmp_path / "r.jsonl", {0: {"index": 0, "job": job_digest(job)}}, [job], "index")
    with pytest.raises(ConfigError, match="older version"):
        check_resume(tmp_path / "r.jsonl", {0: {"index": 0}}, [job], "index")
    assert job_digest(job) != job_digest(dataclasses.replace(job, seed=6))
    # the oracle judges a throw again to replay it: the same job, whatever the replay flag
    from ballcatch.evaluation.oracle import OracleJob

    judged = OracleJob(0, job.throw, {}, False, 5)
    assert job_digest(judged) == job_digest(dataclasses.replace(judged, replay=True))
    # the envelope's jobs of another seed are another run
    from ballcatch.evaluation.envelope import _jobs

    first = _jobs(ScenarioConfig(), 1, 5, "projected")
    other = _jobs(ScenarioConfig(), 1, 6, "projected")
    done = {j.key: {"key": j.key, "job": job_digest(j)} for j in first}
    check_resume(tmp_path / "e.jsonl", done, first, "key")
    with pytest.raises(ConfigError, match="another run"):
        check_resume(tmp_path / "e.jsonl", done, other, "key")


def test_wilson_intervals():
    assert wilson_interval(0, 0) == [0.0, 1.0]
    low, high = wilson_interval(35, 100)
    assert low == pytest.approx(0.2636, abs=1e-3) and high == pytest.approx(0.4474, abs=1e-3)
    low, high = wilson_interval(10, 10)
    assert high == pytest.approx(1.0) and low == pytest.approx(0.7225, abs=1e-3)


def test_the_summary_counts_outcomes_strategies_and_reasons():
    def record(i, outcome, strategy, **details):
        result = {
            "outcome": outcome, "strategy": strategy, "prediction_error_at_catch": 0.01 * i,
            "plan_latency_ms": 5.0 + i, "plan_latencies_ms": [5.0 + i, 1.0],
            "late_plans": i % 2, "safety": {"torque_saturation_periods": i % 2},
            "details": details,
        }  # fmt: skip
        return {"index": i, "throw": {}, "result": result}

    records = [
        record(0, "caught", "direct"),
        record(1, "caught", "indirect"),
        record(2, "dropped", "indirect", ball_on_floor_at_end=True),
        record(3, "no_catch", "none", no_catch_reason="no throw detected"),
        {"index": 4, "throw": {}, "error": "Traceback ..."},
    ]
    declined = record(5, "no_catch", "none", no_catch_reason="planner declined")
    declined["result"]["rejections"] = {
        "direct joint range of joint5": 7, "direct joint speed of joint3": 3,
        "indirect unreachable": 4, "indirect joint range of joint5": 6,
        "moving plate hits the ball": 2,
    }  # fmt: skip
    assert failure_reason(declined["result"]) == (
        "no catch: direct joint range of joint5; indirect joint range of joint5; "
        "moving plate hits the ball"
    )
    s = summarize(records)
    assert (s["n"], s["caught"], s["errors"]) == (4, 2, 1)
    assert s["catch_rate"] == 0.5 and s["catch_rate_ci95"] == wilson_interval(2, 4)
    assert s["by_strategy"]["indirect"] == {
        "n": 2, "caught": 1, "catch_rate": 0.5, "catch_rate_ci95": wilson_interval(1, 2)
    }  # fmt: skip
    assert s["outcomes"]["dropped"] == 1 and s["outcomes"]["missed"] == 0
    assert s["failure_reasons"] == {
        "dropped: rolled off the plate": 1,
        "no catch: no throw detected": 1,
    }
    assert s["first_plan_latency_ms"]["median"] == pytest.approx(6.5)
    assert s["plan_latency_ms"]["n"] == 8 and s["plan_latency_ms"]["max"] == pytest.approx(8.0)
    assert s["late_plans"] == 2 and s["episodes_with_late_plans"] == 2
    assert s["episodes_with_safety_events"]["torque_saturation_periods"] == 2
    assert list(s["by_strategy"]) == ["direct", "indirect", "none"]


def test_distributions_are_seeded_per_throw_and_round_trip_through_json_lines(tmp_path):
    a, b = PAPER.sample(5, seed=3), PAPER.sample(8, seed=3)
    for t, u in zip(a, b[:5], strict=True):  # a prefix of a larger campaign is the same
        np.testing.assert_array_equal(t.position, u.position)
    assert not np.allclose(PAPER.sample(1, seed=4)[0].position, a[0].position)
    for t in PAPER.sample(50, seed=0):
        assert 2.3 <= t.position[1] <= 2.6 and 1.2 <= t.position[2] <= 1.6
    path = tmp_path / "throws.jsonl"
    write_throws(b, path)
    back = read_throws(path)
    np.testing.assert_allclose([t.velocity for t in back], [t.velocity for t in b], rtol=1e-15)
    # an arrival distribution gives the asked speed and descent at the aim (drag-free)
    d = ThrowDistribution("test", "arrival", (0.5, 0.3, 1.0), (0.5, 0.3, 1.0), (0.5, 0.5),
                          speed=(3.0, 3.0), descent_deg=(60.0, 60.0))  # fmt: skip
    t = d.throw(0, 0)
    v = t.velocity + np.array([0.0, 0.0, -9.81]) * 0.5
    assert np.linalg.norm(v) == pytest.approx(3.0)
    assert np.degrees(np.arctan2(-v[2], -v[1])) == pytest.approx(60.0)
    p = t.position + t.velocity * 0.5 + 0.5 * np.array([0.0, 0.0, -9.81]) * 0.25
    np.testing.assert_allclose(p, [0.5, 0.3, 1.0], atol=1e-12)


def test_bad_throw_lines_and_distributions_are_named(tmp_path):
    path = tmp_path / "throws.jsonl"
    path.write_text('{"position": [0.5, 2, 1.2], "velocity": [0, -3, 2]}\n{"position": [1]}\n')
    with pytest.raises(ThrowError, match=r"throws\.jsonl:2\.position"):
        read_throws(path)
    path.write_text("not json\n")
    with pytest.raises(ThrowError, match=r"throws\.jsonl:1: not valid JSON"):
        read_throws(path)
    with pytest.raises(ValueError, match="speed: needed"):
        ThrowDistribution("x", "arrival", (0, 0, 1), (0, 0, 1), (0.5, 0.6))
    with pytest.raises(ValueError, match="flight_time: expected low <= high"):
        ThrowDistribution("x", "aimed", (0, 0, 1), (0, 0, 1), (0.6, 0.5), (0, 2, 1), (0, 2, 1))
    with pytest.raises(ValueError, match="unknown field 'sped'"):
        ThrowDistribution.from_dict({"sped": 1})


def test_rejections_are_values_whose_labels_carry_no_numbers():
    from ballcatch.planning.plan import Limit, Phase, Rejection

    r = Rejection("moving", Limit.JOINT_SPEED, Phase.TRANSFER, 3, 0.91, 5.9, 5.166)
    assert r.label == "moving joint speed of joint3"
    assert r.excess == pytest.approx(5.9 / 5.166 - 1.0)
    assert Rejection("direct", Limit.UNREACHABLE, Phase.CATCH, t=0.7).label == "direct unreachable"
    assert Rejection("indirect", Limit.HITS_BALL, Phase.TRANSFER).excess is None
    assert json.loads(json.dumps(r.to_dict()))["limit"] == "joint speed"
    assert "at t=0.910 s" in str(r)


def _blas_threads() -> list[int]:
    from threadpoolctl import threadpool_info

    return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]


def test_pool_workers_run_blas_on_one_thread():
    import os
    from concurrent.futures import ProcessPoolExecutor

    from ballcatch.workers import init_worker

    with ProcessPoolExecutor(1, initializer=init_worker, initargs=(os.getpid(),)) as pool:
        threads = pool.submit(_blas_threads).result()
    assert threads and set(threads) == {1}
