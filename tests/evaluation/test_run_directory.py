"""Campaign directories that cannot lose or mix data: the manifest a resume must match, the lock
that refuses a second run, records validated on read, errored episodes retried once, workers
that die with their parent, Ray as an optional extra that fails fast; atomic outputs, the
table cache rebuilt when corrupt, and ``catch --out`` that refuses a non-empty directory.

Most tests run a stand-in episode (`_fake_job`) so that they check the files in a second; the
orphan test runs a real two-worker campaign in a subprocess."""

from __future__ import annotations

import hashlib
import json
import os
import platform
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

from ballcatch.config import ConfigError, ScenarioConfig, config_to_dict, replace, save_config
from ballcatch.evaluation import backends, runner
from ballcatch.evaluation import campaign as campaign_module
from ballcatch.evaluation.campaign import CAMPAIGN_RECORD, run_campaign
from ballcatch.evaluation.records import completed
from ballcatch.evaluation.runner import RunOptions, config_sha256, run_directory
from ballcatch.sim.distributions import PAPER, write_throws

SRC = Path(__file__).resolve().parents[2] / "src"
CALLS: list[int] = []  # indices run by `_fake_job` (in this process, workers=1)
FAIL_ONCE: set[int] = set()  # indices whose first run crashes


def _fake_job(job):
    """A stand-in for `run_job`: a result in no time (index 2 is a sim_error outcome), or a
    crash record for an index in FAIL_ONCE (once)."""
    CALLS.append(job.index)
    record = {"index": job.index, "throw": job.throw}
    if job.index in FAIL_ONCE:
        FAIL_ONCE.discard(job.index)
        record["error"] = "Traceback ...\nRuntimeError: injected"
        return record
    outcome = "sim_error" if job.index == 2 else ("caught" if job.index % 2 else "no_catch")
    strategy = "direct" if outcome == "caught" else "none"
    record["result"] = {"outcome": outcome, "strategy": strategy, "details": {}}
    return record


@pytest.fixture
def fake(monkeypatch):
    """Episodes by `_fake_job`, no report."""
    monkeypatch.setattr(campaign_module, "run_job", _fake_job)
    CALLS.clear()
    FAIL_ONCE.clear()
    return CALLS


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _run(throws, out, **kwargs):
    options = RunOptions(workers=1, progress=False, **kwargs)
    return run_campaign(out, None, options, throws=throws, report=False)


def test_the_manifest_names_the_run_and_a_resume_must_match_it(tmp_path, fake, monkeypatch,
                                                                capsys):  # fmt: skip
    from ballcatch.cli import main

    monkeypatch.setattr(campaign_module, "write_report", lambda *a, **k: None)
    out = tmp_path / "run"
    args = ["campaign", "--n", "3", "--distribution", "paper", "--seed", "4", "--out", str(out),
            "--workers", "1", "--no-progress"]  # fmt: skip
    assert main(args) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["kind"] == "campaign" and manifest["seed"] == 4
    assert manifest["throws"]["source"] == "distribution"
    assert manifest["throws"]["name"] == "paper"
    assert manifest["throws"]["params"] == json.loads(json.dumps(PAPER.to_dict()))
    assert manifest["config_sha256"] == config_sha256(config_to_dict(ScenarioConfig()))
    assert manifest["perception"] == "projected" and manifest["robot"] == "rx90b"
    assert manifest["code"]["version"] == "0.1.0" and manifest["code"]["git"]
    assert manifest["created"].startswith("20") and manifest["extent"]["n_throws"] == 3
    # what ran it: the installed versions (a `make setup` environment: the lock's)
    env = manifest["environment"]
    assert env["packages"]["mujoco"] == mujoco.__version__
    assert env["packages"]["numpy"] == np.__version__
    assert env["python"] == platform.python_version() and env["cpu"]
    before = (out / "results.jsonl").read_text()
    # another seed, distribution, perception or scenario: refused with one line, nothing run
    config = tmp_path / "other.toml"
    save_config(replace(ScenarioConfig(), seed=99), config)
    for change, field in (
        (["--seed", "5"], "seed"),
        (["--distribution", "close"], "throws"),
        (["--perception", "synthetic"], "perception"),
        (["--config", str(config)], "config_sha256"),
    ):
        capsys.readouterr()
        CALLS.clear()
        changed = list(args)
        for flag, value in zip(change[::2], change[1::2], strict=True):
            if flag in changed:
                changed[changed.index(flag) + 1] = value
            else:
                changed += [flag, value]
        assert main(changed) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("ballcatch: error: --out: ")
        assert f"{out} holds another run (manifest.json: {field}" in err[0]
        assert CALLS == []
    assert (out / "results.jsonl").read_text() == before
    assert json.loads((out / "manifest.json").read_text()) == manifest
    # the same run with more throws resumes; the manifest records the resume
    capsys.readouterr()
    assert main([*args[:2], "5", *args[3:]]) == 0
    assert CALLS == [3, 4]
    resumed = json.loads((out / "manifest.json").read_text())
    assert resumed["created"] == manifest["created"] and len(resumed["resumed"]) == 1
    assert resumed["resumed"][0]["extent"]["n_throws"] == 5
    # a new code version resumes with a warning line
    resumed["code"]["git"] = "0" * 40
    (out / "manifest.json").write_text(json.dumps(resumed))
    capsys.readouterr()
    assert main([*args[:2], "5", *args[3:]]) == 0
    err = capsys.readouterr().err
    assert "ballcatch: warning:" in err and "another code version" in err
    # a throws file is known by its sha256
    throws_file = tmp_path / "throws.jsonl"
    write_throws(PAPER.sample(2, seed=1), throws_file)
    other = tmp_path / "from_file"
    assert main(["campaign", "--throws", str(throws_file), "--out", str(other), "--workers", "1",
                 "--no-progress"]) == 0  # fmt: skip
    manifest = json.loads((other / "manifest.json").read_text())
    assert manifest["throws"] == {
        "source": "file", "sha256": hashlib.sha256(throws_file.read_bytes()).hexdigest()
    }  # fmt: skip
    assert manifest["extent"]["throws_sha256"] == manifest["throws"]["sha256"]
    write_throws(PAPER.sample(2, seed=2), throws_file)
    assert main(["campaign", "--throws", str(throws_file), "--out", str(other), "--workers", "1",
                 "--no-progress"]) == 2  # fmt: skip
    # an unreadable manifest is refused, not overwritten
    (other / "manifest.json").write_text("{torn")
    with pytest.raises(ConfigError, match="unreadable manifest"):
        _run(PAPER.sample(2, seed=1), other)


def test_a_second_run_on_a_locked_directory_is_refused_at_once(tmp_path, fake):
    out = tmp_path / "run"
    throws = PAPER.sample(2, seed=1)
    manifest = runner.make_manifest("campaign", 0, ScenarioConfig(), None)
    with run_directory(out, manifest, out / "results.jsonl"):
        began = time.perf_counter()
        with pytest.raises(ConfigError, match="another run holds its lock") as error:
            _run(throws, out)
        assert time.perf_counter() - began < 5.0
        assert str(out) in str(error.value) and str(os.getpid()) in str(error.value)
        assert not (out / "results.jsonl").exists() and CALLS == []
    assert (out / ".lock").is_file()  # released, not removed: the next run takes it
    _run(throws, out)
    assert [r["index"] for r in _lines(out / "results.jsonl")] == [0, 1]
    (tmp_path / "file").write_text("")
    with pytest.raises(ConfigError, match="is a file, not a directory"):
        _run(throws, tmp_path / "file")


def test_records_are_validated_on_read(tmp_path, fake):
    out = tmp_path / "run"
    throws = PAPER.sample(3, seed=1)
    _run(throws, out)
    path = out / "results.jsonl"
    good = path.read_text().splitlines()
    assert [r["attempt"] for r in _lines(path)] == [1, 1, 1]
    CALLS.clear()
    # a record missing its result, or with a wrong type, before the last line: file and line
    for bad in ({"index": 1, "throw": {}}, {"index": "1", "throw": {}, "result": {}},
                {"index": 1, "throw": {}, "result": {}, "job": 5}, [1, 2], "garbage"):  # fmt: skip
        text = json.dumps(bad) if not isinstance(bad, str) else bad
        path.write_text("\n".join([good[0], text, good[2]]) + "\n")
        with pytest.raises(ConfigError, match=r"results\.jsonl:2: not a valid record"):
            _run(throws, out)
    assert CALLS == []
    # an unreadable last line (newline and all) is torn: cut, and its episode runs again
    path.write_text("\n".join([good[0], good[1], '{"index": 2, "thr']) + "\n")
    _run(throws, out)
    assert CALLS == [2]
    assert path.read_text().splitlines()[:2] == good[:2]
    assert [r["index"] for r in _lines(path)] == [0, 1, 2]
    # a whole record without its newline is torn too (appending would merge into it)
    CALLS.clear()
    path.write_text("\n".join(good))
    _run(throws, out)
    assert CALLS == [2] and len(path.read_text().splitlines()) == 3
    assert set(completed(path, schema=CAMPAIGN_RECORD)) == {0, 1, 2}


def test_an_errored_episode_is_retried_once_on_resume(tmp_path, fake):
    out = tmp_path / "run"
    throws = PAPER.sample(4, seed=1)
    FAIL_ONCE.update({1, 3})
    first = _run(throws, out)
    assert first["errors"] == 2 and CALLS == [0, 1, 2, 3]
    path = out / "results.jsonl"
    assert [("error" in r, r["attempt"]) for r in _lines(path)] == [
        (False, 1), (True, 1), (False, 1), (True, 1)
    ]  # fmt: skip
    # resume: the two crashes run again (the sim_error outcome of 2 is a result: not retried)
    CALLS.clear()
    FAIL_ONCE.add(3)  # 3 crashes again
    second = _run(throws, out)
    assert CALLS == [1, 3] and second["errors"] == 1
    records = _lines(path)  # rewritten: one record per index, the retry in place
    assert [r["index"] for r in records] == [0, 1, 2, 3]
    assert records[1]["attempt"] == 2 and records[1]["result"]["outcome"] == "caught"
    assert records[2]["result"]["outcome"] == "sim_error" and records[2]["attempt"] == 1
    assert records[3]["attempt"] == 2 and "error" in records[3]
    # once only: a third run retries nothing
    CALLS.clear()
    third = _run(throws, out)
    assert CALLS == [] and third == second
    assert _lines(path) == records


def _children(pid: int) -> set[int]:
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.add(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_campaign_leaves_no_workers_and_holds_its_lock_while_it_runs(
    tmp_path, lut_table, lut_cache, capsys
):
    from ballcatch.cli import main

    cfg = ScenarioConfig()
    config = tmp_path / "short.toml"
    save_config(replace(cfg, catching=replace(cfg.catching, duration=3.0)),
                config)  # fmt: skip
    out = tmp_path / "run"
    args = ["campaign", "--n", "6", "--seed", "1", "--out", str(out), "--config", str(config),
            "--workers", "2", "--no-progress"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(SRC), "BALLCATCH_CACHE": str(lut_cache)}
    parent = subprocess.Popen([sys.executable, "-m", "ballcatch.cli", *args], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    workers: set[int] = set()
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and len(workers) < 2 and parent.poll() is None:
            time.sleep(0.2)
            workers = {pid for pid in _children(parent.pid) if _alive(pid)}
        assert len(workers) >= 2, parent.stderr.read().decode() if parent.poll() else workers
        # the running campaign holds the directory: a second one is refused at once
        capsys.readouterr()
        assert main(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "another run holds its lock" in err[0]
        assert str(parent.pid) in err[0]
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and any(_alive(pid) for pid in workers):
            time.sleep(0.1)
        assert not [pid for pid in workers if _alive(pid)], "orphaned workers"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        for pid in workers | _children(parent.pid):  # only left if the test failed
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_the_ray_backend_without_ray_is_one_clear_line(tmp_path, monkeypatch, capsys):
    from ballcatch.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    out = tmp_path / "run"
    with pytest.raises(ConfigError, match=r"pip install 'ballcatch\[ray\]'"):
        run_campaign(
            out, options=RunOptions(backend="ray", progress=False), throws=PAPER.sample(1, seed=1)
        )
    assert not out.exists()  # refused before anything is written
    assert main(["campaign", "--n", "1", "--out", str(out), "--backend", "ray",
                 "--no-progress"]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ballcatch: error: --backend: ray: the ray package")


def test_a_ray_address_that_does_not_answer_fails_within_seconds(tmp_path, capsys,
                                                                  monkeypatch):  # fmt: skip
    """Nothing listening, a listener that never answers, one that is not a gRPC server: each
    refused before `ray.init` (which retries such an address for minutes)."""
    import threading

    from ballcatch.cli import main

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "run"
    for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        began = time.perf_counter()
        with pytest.raises(ConfigError, match="no Ray cluster answers there"):
            run_campaign(out, options=RunOptions(backend="ray", ray_address=address,
                         progress=False), throws=PAPER.sample(1, seed=1))  # fmt: skip
        assert time.perf_counter() - began < 30.0
    assert not out.exists()
    assert main(["oracle", "--n", "1", "--out", str(out), "--backend", "ray", "--ray-address",
                 f"127.0.0.1:{port}", "--no-progress"]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--ray-address: 127.0.0.1:{port}: no Ray cluster" in err[0]
    monkeypatch.setattr(backends, "RAY_CONNECT_TIMEOUT", 1.0)  # 10 s by default
    with socket.socket() as silent:  # accepts connections (the backlog), never answers
        silent.bind(("127.0.0.1", 0))
        silent.listen(4)
        began = time.perf_counter()
        with pytest.raises(ConfigError, match="no Ray cluster answers there"):
            backends.check_backend("ray", f"127.0.0.1:{silent.getsockname()[1]}")
        assert time.perf_counter() - began < 5.0
    with socket.socket() as http:  # answers, but not as a gRPC server
        http.bind(("127.0.0.1", 0))
        http.listen(4)

        def answer() -> None:
            conn, _ = http.accept()
            conn.recv(100)
            conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")
            conn.close()

        thread = threading.Thread(target=answer, daemon=True)
        thread.start()
        with pytest.raises(ConfigError, match="not a Ray cluster"):
            backends.check_backend("ray", f"127.0.0.1:{http.getsockname()[1]}")
        thread.join(5)


def test_outputs_are_written_to_a_temporary_name_and_renamed(tmp_path):
    from ballcatch.atomic import atomic_path, is_temporary, open_atomic, write_atomic

    path = tmp_path / "summary.json"
    write_atomic(path, "old\n")
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".json" and is_temporary(tmp.name)
        tmp.write_text("half")
        raise RuntimeError("crash mid-write")
    assert path.read_text() == "old\n"  # the old file, not a cut one
    with pytest.raises(RuntimeError), open_atomic(path) as f:
        f.write("half")
        raise RuntimeError("disk full")
    assert path.read_text() == "old\n"
    with open_atomic(path) as f:
        f.write("new\n")
    assert path.read_text() == "new\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]  # no leftovers


def test_a_corrupt_table_cache_is_rebuilt_with_a_warning(tmp_path, robot, lut_table,
                                                         monkeypatch):  # fmt: skip
    from ballcatch.planning import lut

    grid = lut_table.grid
    path = lut.table_path(robot, grid, tmp_path)
    lut_table.save(path)
    whole = path.read_bytes()
    builds = []
    monkeypatch.setattr(lut, "build_table", lambda *a, **k: builds.append(1) or lut_table)
    for broken in (whole[: len(whole) // 2], b"", b"PK\x03\x04garbage", b"not a zip"):
        path.write_bytes(broken)
        with pytest.warns(RuntimeWarning, match="unreadable look-up-table cache"):
            table = lut.load_or_build(robot, grid, directory=tmp_path, progress=False)
        assert table is lut_table
        assert lut.ManipulabilityTable.load(path).key == lut_table.key  # written again, whole
    assert len(builds) == 4
    assert lut.load_or_build(robot, grid, directory=tmp_path, progress=False).key == lut_table.key
    assert len(builds) == 4  # a good cache is used as it is


def test_catch_out_refuses_a_non_empty_directory_unless_forced(tmp_path, lut_table, lut_cache,
                                                               monkeypatch, capsys):  # fmt: skip
    from ballcatch.cli import main
    from ballcatch.evaluation.episode_outputs import prepare_output

    monkeypatch.setenv("BALLCATCH_CACHE", str(lut_cache))
    out = tmp_path / "catch"
    out.mkdir()
    (out / "result.json").write_text('{"stale": true}\n')
    (out / "episode.mp4").write_bytes(b"stale video")
    (out / ".log.tmp-0123456789ab.csv").write_text("cut")
    cfg = ScenarioConfig()
    config = tmp_path / "short.toml"
    save_config(replace(cfg, catching=replace(cfg.catching, duration=1.5)),
                config)  # fmt: skip
    args = ["catch", "--default", "toss", "--out", str(out), "--config", str(config)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not empty" in err[0] and "--force" in err[0]
    assert (out / "episode.mp4").read_bytes() == b"stale video"  # untouched
    assert main([*args, "--force"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["log.csv", "measurements.csv", "result.json", "scene.json", "trajectory.png"]
    assert "outcome" in json.loads((out / "result.json").read_text())
    # --force clears only what a catch writes: anything else is refused, not deleted
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match=r"'notes\.txt', which is not an episode's output"):
        prepare_output(out, force=True)
    assert (out / "notes.txt").is_file() and (out / "result.json").is_file()
    (out / "notes.txt").unlink()
    (out / "sub").mkdir()
    with pytest.raises(ConfigError, match="'sub'"):
        prepare_output(out, force=True)
    with pytest.raises(ConfigError, match="is a file"):
        prepare_output(out / "result.json")
    prepare_output(tmp_path / "new")  # a missing directory is fine (write_episode makes it)


def test_an_older_directory_without_a_manifest_gets_one_when_its_run_goes_through(
    tmp_path, fake, capsys
):
    out = tmp_path / "run"
    throws = PAPER.sample(2, seed=1)
    _run(throws, out, seed=3)
    (out / "manifest.json").unlink()  # as an older version left it
    capsys.readouterr()
    with pytest.raises(ConfigError, match="record 0 was written for another run"):
        _run(throws, out, seed=4)
    assert "results without a manifest.json" in capsys.readouterr().err
    assert not (out / "manifest.json").exists()  # a refused run does not claim the directory
    _run(throws, out, seed=3)
    assert json.loads((out / "manifest.json").read_text())["seed"] == 3


def _fake_oracle_job(job):
    return {"index": job.index, "catchable": job.index % 2 == 0, "strategy": "direct",
            "reason": "", "margin": 0.5, "t_start": 0.1, "contacts": [], "builds": 1,
            "seconds": 0.0}  # fmt: skip


def _fake_envelope_job(job):
    base = {"key": job.key, "bin": job.bin, "index": job.index, "kind": job.kind}
    if job.kind == "oracle":
        return {**base, "catchable": True, "strategy": "direct", "reason": "", "margin": 0.5}
    return {**base, "outcome": "caught", "reason": "", "strategy": "direct", "planned": True,
            "rejections": {}, "plan_latencies_ms": [1.0], "late_plans": 0}  # fmt: skip


def _fake_sweep_job(job):
    return {"key": job.key, "point": job.point, "index": job.index, "outcome": "caught",
            "reason": "", "strategy": "direct", "bounces": 0, "settle_time_s": 0.5}  # fmt: skip


def test_the_oracle_the_envelope_and_sweeps_have_the_same_manifest_and_lock(tmp_path, monkeypatch):
    from ballcatch.evaluation import envelope, oracle, sweep
    from ballcatch.evaluation.runner import throws_source

    monkeypatch.setattr(oracle, "run_oracle_job", _fake_oracle_job)
    monkeypatch.setattr(envelope, "run_envelope_job", _fake_envelope_job)
    monkeypatch.setattr(sweep, "run_sweep_job", _fake_sweep_job)
    throws = PAPER.sample(2, seed=1)
    points = sweep.grid([1000.0], [50.0], [0.06], rigid=True)

    def options(seed: int) -> RunOptions:
        return RunOptions(seed=seed, workers=1, progress=False, source=throws_source(PAPER))

    runs = {
        "oracle": (lambda out, seed: oracle.run_oracle(
            out, None, options(seed), throws=throws), "oracle.jsonl"),
        "envelope": (lambda out, seed: envelope.run_envelope(
            out, None, options(seed), n_per_bin=1, top_speed=3.0), "envelope_records.jsonl"),
        "sweep": (lambda out, seed: sweep.run_sweep(
            out, None, options(seed), throws=throws, points=points, impact=False),
            "sweep_records.jsonl"),
    }  # fmt: skip
    for kind, (run, records) in runs.items():
        out = tmp_path / kind
        run(out, 3)
        manifest = json.loads((out / "manifest.json").read_text())
        assert manifest["kind"] == kind and manifest["seed"] == 3 and manifest["robot"] == "rx90b"
        assert manifest["config_sha256"] == config_sha256(config_to_dict(ScenarioConfig()))
        lines = _lines(out / records)
        assert lines and all(len(r["job"]) == 16 and r["attempt"] == 1 for r in lines)
        before = (out / records).read_text()
        with pytest.raises(ConfigError, match=r"holds another run \(manifest\.json: seed 3"):
            run(out, 4)
        with run_directory(out, manifest, out / records):
            with pytest.raises(ConfigError, match="another run holds its lock"):
                run(out, 3)
        assert (out / records).read_text() == before
        run(out, 3)  # the same run resumes: nothing to do
        assert (out / records).read_text() == before
    assert json.loads((tmp_path / "sweep" / "manifest.json").read_text())["extent"]["points"] == [
        "rigid", "k1000-c50-t0.06"
    ]  # fmt: skip


def test_the_code_version_is_the_checkout_s_commit_or_unknown(tmp_path, monkeypatch):
    version = runner.code_version()
    assert version["version"] == "0.1.0"
    commit = version["git"].removesuffix("-dirty")
    root = Path(runner.__file__).resolve().parents[3]
    if (root / ".git").exists():  # run from a checkout (CI, a clone): its commit
        assert len(commit) == 40 and int(commit, 16) >= 0
    else:  # run from a copy of the source tree without its history
        assert commit == "unknown"
    # installed outside a git checkout (or inside someone else's): unknown, not a failure
    fake = tmp_path / "site" / "ballcatch" / "evaluation" / "runner.py"
    monkeypatch.setattr(runner, "__file__", str(fake))
    assert runner.code_version()["git"] == "unknown"
    outer = tmp_path / "project"  # a venv inside another project's checkout
    fake = outer / "venv" / "lib" / "ballcatch" / "evaluation" / "runner.py"
    fake.parent.mkdir(parents=True)
    (outer / "venv" / "pyproject.toml").write_text("")
    subprocess.run(["git", "init", "-q", str(outer)], check=True)
    subprocess.run(["git", "-C", str(outer), "-c", "user.name=t", "-c", "user.email=t@t",
                    "commit", "-q", "--allow-empty", "-m", "x"], check=True)  # fmt: skip
    monkeypatch.setattr(runner, "__file__", str(fake))
    assert runner.code_version()["git"] == "unknown"
