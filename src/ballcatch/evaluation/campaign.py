"""Monte Carlo campaigns: many seeded episodes on a process pool or on Ray, streamed to disk.

Throw ``i`` of a campaign runs with the episode seed ``SeedSequence([seed, i])`` (as an integer,
`ballcatch.evaluation.runner.episode_seed`), so its result depends on the throw, the scenario
and the campaign seed only: not on the backend, the number of workers or the order in which
episodes finish. Results go to ``DIR/results.jsonl`` as they finish, one line per throw,
``{"index": i, "throw": {...}, "result": {...}}`` (or ``"error": traceback`` for an episode that
crashed), in a run directory (`ballcatch.evaluation.runner`: manifest, lock, resume: indices
already in the file are not run again). ``DIR/summary.json`` is written from the whole file at
the end (`ballcatch.evaluation.summary`), and the HTML report.

The wall-clock plan latencies (``plan_latency_ms``, ``plan_latency_max_ms``,
``plan_latencies_ms``) and the count of plans later than their budget (``late_plans``) are the
only fields of a result that depend on the machine (with ``[planning] timing = "measured"``
the whole episode does).
"""

from __future__ import annotations

import os
import traceback
from dataclasses import dataclass
from pathlib import Path

from ballcatch.atomic import write_json
from ballcatch.config import ScenarioConfig, config_from_dict, config_to_dict
from ballcatch.evaluation.records import Record, RecordSchema
from ballcatch.evaluation.report import write_report
from ballcatch.evaluation.runner import (
    Experiment,
    RunOptions,
    episode_seed,
    in_job_order,
    make_manifest,
    run_experiment,
    throws_sha256,
)
from ballcatch.evaluation.summary import failure_reason, summarize
from ballcatch.planning import lut
from ballcatch.robot import robot_from_config
from ballcatch.sim.episode import run_episode
from ballcatch.sim.throws import Throw, throw_from_dict

MACHINE_FIELDS = ("plan_latency_ms", "plan_latency_max_ms", "plan_latencies_ms", "late_plans")


@dataclass(frozen=True)
class Job:
    """One episode to run: the throw's index and JSON form, the scenario's dict form, the
    episode seed and the image source."""

    index: int
    throw: dict
    config: dict
    seed: int
    perception: str | None


class CampaignRecord(Record):
    """A line of ``results.jsonl``: the throw's index and JSON form."""

    index: int
    throw: dict


class CampaignResult(CampaignRecord):
    """A campaign record of an episode that ran: its result (`ballcatch.sim.episode`)."""

    result: dict


class CampaignError(CampaignRecord):
    """A campaign record of an episode that raised: the traceback."""

    error: str


#: Campaign records (`run_job`).
CAMPAIGN_RECORD = RecordSchema(CampaignResult, CampaignError)

_TABLE = None  # the look-up table, loaded once per worker process
_TABLE_ROBOT = None  # the robot it was built for


def worker_table(cfg: ScenarioConfig) -> lut.ManipulabilityTable:
    """The scenario's look-up table, kept for the next job of this worker process (a sweep may
    change the catch region per job): every episode-running experiment's jobs use it."""
    global _TABLE, _TABLE_ROBOT
    grid = lut.GridSpec.from_config(cfg)
    if _TABLE is None or (_TABLE.grid, _TABLE_ROBOT) != (grid, cfg.robot.name):
        _TABLE = lut.load_or_build(robot_from_config(cfg.robot), grid, progress=False)
        _TABLE_ROBOT = cfg.robot.name
    return _TABLE


def run_job(job: Job) -> dict:
    """Run one episode; a crash becomes an error record with its traceback."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    record = {"index": job.index, "throw": job.throw}
    try:
        cfg = config_from_dict(job.config)
        table = worker_table(cfg)
        throw = throw_from_dict(job.throw, f"throw {job.index}")
        episode = run_episode(cfg, throw, seed=job.seed, perception=job.perception, table=table)
        record["result"] = episode.result.to_dict()
    except Exception:
        record["error"] = traceback.format_exc()
    return record


def episode_fields(job: Job) -> tuple[dict, dict]:
    """Run one episode (`run_job`) for an experiment's record: the fields every experiment
    keeps (``outcome``, ``reason``, ``strategy``, or ``error`` with the traceback) and the
    whole result (empty on an error)."""
    record = run_job(job)
    if "error" in record:
        return {"error": record["error"]}, {}
    r = record["result"]
    reason = "" if r["outcome"] == "caught" else failure_reason(r)
    return {"outcome": r["outcome"], "reason": reason, "strategy": r["strategy"]}, r


def _catch_rate(done: dict) -> dict:
    caught = sum(r.get("result", {}).get("outcome") == "caught" for r in done.values())
    return {"catch_rate": f"{caught / max(1, len(done)):.1%}"}


def run_campaign(
    out: Path,
    cfg: ScenarioConfig | None = None,
    options: RunOptions | None = None,
    *,
    throws: list[Throw],
    report: bool = True,
    envelope: dict | None = None,
) -> dict:
    """Run every throw not yet in ``out/results.jsonl``, append the results as they finish,
    then write ``out/summary.json`` and ``out/report.html``; returns the summary.

    The directory is a run directory (`ballcatch.evaluation.runner`): locked for the run, with
    a ``manifest.json`` a resume must match; errored episodes of an earlier run are retried
    once.

    Args:
        out: the campaign directory (created).
        cfg: the scenario (default: the built-in one).
        options: seed, perception, workers, backend, ... (`RunOptions`, default its defaults).
        throws: the campaign's throws, in index order.
        report: write the HTML report (`ballcatch.evaluation.report`; it runs one episode
            again for its example figures).
        envelope: an ``envelope.json`` summary the report shows beside the campaign.

    Raises:
        ValueError, ConfigError: as `ballcatch.evaluation.runner.run_experiment`.
    """
    cfg, o = cfg or ScenarioConfig(), options or RunOptions()
    manifest = make_manifest("campaign", o.seed, cfg, o.perception, o.source,
                             n_throws=len(throws), throws_sha256=throws_sha256(throws))  # fmt: skip
    experiment = Experiment("results.jsonl", "index", int, CAMPAIGN_RECORD, run_job, "campaign",
                            _catch_rate)  # fmt: skip
    config = config_to_dict(cfg)

    def jobs() -> list[Job]:
        return [Job(i, throw.to_dict(), config, episode_seed(o.seed, i), o.perception)
                for i, throw in enumerate(throws)]  # fmt: skip

    def finish(done: dict, every: list[Job]) -> dict:
        records = in_job_order(done, every, "index")
        summary = summarize(records)
        summary["campaign"] = {
            "seed": o.seed,
            "perception": o.perception or cfg.perception.source,
            "backend": o.backend,
            "workers": o.worker_count,
        }
        write_json(out / "summary.json", summary)
        if report:
            write_report(out, summary, records, cfg, worker_table(cfg), envelope)
        return summary

    return run_experiment(out, experiment, manifest, o, jobs, finish)
