"""Monte Carlo campaigns: many seeded episodes on a process pool or on Ray, streamed to disk.

Throw ``i`` of a campaign runs with the episode seed ``SeedSequence([seed, i])`` (as an integer),
so its result depends on the throw, the scenario and the campaign seed only: not on the backend,
the number of workers or the order in which episodes finish. Results go to
``DIR/results.jsonl`` as they finish, one line per throw,
``{"index": i, "throw": {...}, "result": {...}}`` (or ``"error": traceback`` for an episode that
crashed), so that an interrupted campaign resumes where it stopped: indices already in the file
are not run again. ``DIR/summary.json`` is written from the whole file at the end
(`ballcatch.evaluation.summary`), and the HTML report.

The wall-clock plan latencies (``plan_latency_ms``, ``plan_latency_max_ms``,
``plan_latencies_ms``) and the count of plans later than their budget (``late_plans``) are the
only fields of a result that depend on the machine (with ``[planning] timing = "measured"``
the whole episode does).
"""

from __future__ import annotations

import json
import os
import traceback
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ballcatch.config import ScenarioConfig, config_from_dict, config_to_dict
from ballcatch.sim.throws import Throw, throw_from_dict

BACKENDS = ("local", "ray")
MACHINE_FIELDS = ("plan_latency_ms", "plan_latency_max_ms", "plan_latencies_ms", "late_plans")


def episode_seed(campaign_seed: int, index: int) -> int:
    """The episode seed of throw ``index``: independent of workers and order."""
    return int(np.random.SeedSequence([campaign_seed, index]).generate_state(1, np.uint64)[0])


@dataclass(frozen=True)
class Job:
    """One episode to run: the throw's index and JSON form, the scenario's dict form, the
    episode seed and the image source."""

    index: int
    throw: dict
    config: dict
    seed: int
    perception: str | None


_TABLE = None  # the look-up table, loaded once per worker process
_TABLE_ROBOT = None  # the robot it was built for


def run_job(job: Job) -> dict:
    """Run one episode; a crash becomes an error record with its traceback."""
    global _TABLE, _TABLE_ROBOT
    os.environ.setdefault("MUJOCO_GL", "egl")
    record = {"index": job.index, "throw": job.throw}
    try:
        from ballcatch.planning.lut import GridSpec, load_or_build
        from ballcatch.robot import robot_from_config
        from ballcatch.sim.episode import run_episode

        cfg = config_from_dict(job.config)
        grid = GridSpec.from_config(cfg)  # a sweep may change the catch region per job
        if _TABLE is None or (_TABLE.grid, _TABLE_ROBOT) != (grid, cfg.robot.name):
            _TABLE = load_or_build(robot_from_config(cfg.robot), grid, progress=False)
            _TABLE_ROBOT = cfg.robot.name
        throw = throw_from_dict(job.throw, f"throw {job.index}")
        episode = run_episode(cfg, throw, seed=job.seed, perception=job.perception, table=_TABLE)
        record["result"] = episode.result
    except Exception:
        record["error"] = traceback.format_exc()
    return record


def episode_fields(job: Job) -> tuple[dict, dict]:
    """Run one episode (`run_job`) for an experiment's record: the fields every experiment
    keeps (``outcome``, ``reason``, ``strategy``, or ``error`` with the traceback) and the
    whole result (empty on an error)."""
    from ballcatch.evaluation.summary import failure_reason

    record = run_job(job)
    if "error" in record:
        return {"error": record["error"]}, {}
    r = record["result"]
    reason = "" if r["outcome"] == "caught" else failure_reason(r)
    return {"outcome": r["outcome"], "reason": reason, "strategy": r["strategy"]}, r


def stream_records(
    path: Path,
    fn,
    jobs: list,
    done: dict,
    key: str,
    workers: int,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    total: int | None = None,
    desc: str = "",
    postfix=None,
) -> dict:
    """Run ``fn`` on the jobs (`run_parallel`) and append each record to the JSON Lines file
    ``path`` as it finishes (flushed, so an interrupted run keeps what it did); ``done`` (by the
    records' ``key``) gets them too and is returned. A tqdm bar counts them from ``len(done)``
    to ``total`` and shows ``postfix(done)`` (a dict) beside."""
    bar = None
    if progress and jobs:
        from tqdm import tqdm

        bar = tqdm(total=total or len(done) + len(jobs), initial=len(done), desc=desc)
    digests = {_job_key(job, key): job_digest(job) for job in jobs}
    cut_torn_line(path)
    with path.open("a") as sink:
        for record in run_parallel(fn, jobs, workers, backend, address):
            record["job"] = digests[record[key]]
            sink.write(json.dumps(record) + "\n")
            sink.flush()
            done[record[key]] = record
            if bar is not None:
                bar.update(1)
                if postfix is not None:
                    bar.set_postfix(postfix(done))
    if bar is not None:
        bar.close()
    return done


#: Job fields that do not change a job's result (the oracle's replay adds to a record).
_NOT_IN_DIGEST = ("replay",)


def _job_key(job, key: str):
    return getattr(job, key)


def job_digest(job) -> str:
    """A short hash of everything a job's record depends on (throw, scenario, seed,
    perception, ...: the job's fields but `_NOT_IN_DIGEST`), stored in its record as ``job``."""
    import dataclasses
    import hashlib

    fields = {k: v for k, v in dataclasses.asdict(job).items() if k not in _NOT_IN_DIGEST}
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:16]


def check_resume(path: Path, done: dict, jobs: list, key: str) -> None:
    """Refuse to resume from records of another run: every record kept in ``done`` whose key
    is a job's must carry that job's digest (`job_digest`).

    Raises:
        ConfigError: naming the file and the first mismatching record.
    """
    from ballcatch.config import ConfigError

    for job in jobs:
        record = done.get(_job_key(job, key))
        if record is None:
            continue
        if record.get("job") != job_digest(job):
            why = (
                "was written for another run (its throw, scenario, seed or perception differ)"
                if "job" in record
                else "carries no job digest (written by an older version)"
            )
            raise ConfigError(
                "--out", f"{path}: record {_job_key(job, key)!r} {why}; resume with the same "
                "arguments, or use another --out directory",
            )  # fmt: skip


def cut_torn_line(path: Path) -> None:
    """Cut a JSON Lines file back to its last newline (an interrupted write leaves a torn last
    line; appending to it would merge the next record into it)."""
    if not path.is_file():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with path.open("r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def completed(path: Path, key: str = "index", kind: type = int) -> dict:
    """The records already in a JSON Lines results file, by ``kind(record[key])`` (a torn last
    line is ignored): campaigns and the oracle key by ``index``, the envelope and sweeps by
    their string ``key``."""
    done: dict = {}
    if not path.is_file():
        return done
    for line in path.read_text().splitlines():
        try:
            record = json.loads(line)
            done[kind(record[key])] = record
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            continue  # an interrupted write
    return done


def _run_local(jobs: list, workers: int, fn=None) -> Iterator[dict]:
    fn = fn or run_job
    if workers == 1:
        for job in jobs:
            yield fn(job)
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(workers) as pool:
        futures = [pool.submit(fn, job) for job in jobs]
        for future in as_completed(futures):
            yield future.result()


def run_parallel(
    fn, jobs: list, workers: int, backend: str = "local", address: str | None = None
) -> Iterator[dict]:
    """Run ``fn`` (a picklable top-level function) on every job on a process pool or Ray,
    yielding the records in the order they finish."""
    if backend == "local":
        return _run_local(jobs, min(workers, max(1, len(jobs))), fn)
    return _run_ray(jobs, workers, address, fn)


def _run_ray(jobs: list, workers: int | None, address: str | None, fn=None) -> Iterator[dict]:
    try:
        import ray
    except ImportError as error:  # pragma: no cover - ray is a dependency
        raise RuntimeError("backend ray: the ray package is not installed") from error
    started = False
    if not ray.is_initialized():
        kwargs = {"address": address} if address else {"num_cpus": workers}
        ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
        started = True
    try:
        remote = ray.remote(fn or run_job)
        pending = [remote.remote(job) for job in jobs]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
    finally:
        if started:
            ray.shutdown()


def run_campaign(
    throws: list[Throw],
    out: Path,
    cfg: ScenarioConfig | None = None,
    seed: int = 0,
    perception: str | None = None,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    report: bool = True,
    envelope: dict | None = None,
) -> dict:
    """Run every throw not yet in ``out/results.jsonl``, append the results as they finish,
    then write ``out/summary.json`` and ``out/report.html``; returns the summary.

    Args:
        throws: the campaign's throws, in index order.
        out: the campaign directory (created).
        cfg: the scenario (default: the built-in one).
        seed: the campaign seed (episode seeds derive from it and the index).
        perception: image source for every episode (default: the scenario's).
        workers: parallel episodes (default: all cores; Ray: its cluster's CPUs when given an
            address).
        backend: ``local`` (a process pool) or ``ray``.
        ray_address: an existing Ray cluster (``ray://host:10001`` or ``auto``); else a local
            Ray instance is started for the campaign.
        progress: show a progress bar with the running catch rate.
        report: write the HTML report (`ballcatch.evaluation.report`; it runs one episode
            again for its example figures).
        envelope: an ``envelope.json`` summary the report shows beside the campaign.
    """
    from ballcatch.evaluation.summary import summarize

    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    if workers is not None and workers < 1:
        raise ValueError(f"workers: must be >= 1, got {workers}")
    cfg = cfg or ScenarioConfig()
    out.mkdir(parents=True, exist_ok=True)
    results_path = out / "results.jsonl"
    done = completed(results_path)
    config = config_to_dict(cfg)
    every = [
        Job(i, throw.to_dict(), config, episode_seed(seed, i), perception)
        for i, throw in enumerate(throws)
    ]
    check_resume(results_path, done, every, "index")
    jobs = [job for job in every if job.index not in done]
    workers = workers or os.cpu_count() or 1

    def catch_rate(done: dict) -> dict:
        caught = sum(r.get("result", {}).get("outcome") == "caught" for r in done.values())
        return {"catch_rate": f"{caught / max(1, len(done)):.1%}"}

    stream_records(results_path, run_job, jobs, done, "index", workers, backend, ray_address,
                   progress, len(throws), "campaign", catch_rate)  # fmt: skip
    records = [done[i] for i in sorted(done) if i < len(throws)]
    summary = summarize(records)
    summary["campaign"] = {
        "seed": seed,
        "perception": perception or cfg.perception.source,
        "backend": backend,
        "workers": workers,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if report:
        from ballcatch.evaluation.report import write_report
        from ballcatch.planning.lut import GridSpec, load_or_build
        from ballcatch.robot import robot_from_config

        grid = GridSpec.from_config(cfg)
        table = (
            _TABLE
            if _TABLE is not None and (_TABLE.grid, _TABLE_ROBOT) == (grid, cfg.robot.name)
            else load_or_build(robot_from_config(cfg.robot), grid, progress=False)
        )
        write_report(out, summary, records, cfg, table, envelope)
    return summary
