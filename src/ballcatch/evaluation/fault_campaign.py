"""The fault campaign: N episodes per fault kind on the same seeded throws, and the fault-free
baseline beside them.

Throw ``i`` is throw ``i`` of the scenario's throw distribution (``paper``) drawn with the
campaign seed, and runs with the episode seed `ballcatch.evaluation.runner.episode_seed`
(seed, i) under every kind: the ``none`` row is the same throws and seeds without a fault (a
paired baseline), and a fault's parameters are drawn from that episode seed
(`ballcatch.sim.faults.draw_fault`), so a record depends on the throw, the kind and the seed
only, not on the workers or the order.

The campaign directory is a run directory (`ballcatch.evaluation.runner`):
``DIR/manifest.json`` (kind ``faults``, the seed, the ``paper`` distribution, the scenario's
hash, the perception; ``extent``: n and the kinds) that a resume must match, ``DIR/.lock``
held for the run (a second run on the directory is refused), the records validated on read (a
torn last line is cut), an episode that raised retried once on resume, and every output
written atomically.

Records stream to ``DIR/fault_records.jsonl`` (one line per kind and throw): the outcome, the
fault's parameters and what it did, the safety judge's counts of the episode
(``safety_violations``: ``result["safety"]["violations_judged"]``,
`ballcatch.sim.safety_judge.safety_violations`, judged once, in the episode), whether the
safety supervisor tripped and its first event, or ``error`` with the traceback for an episode
that raised. The judge holds every kind to the robot's rated torque limits: for
``torque_limit`` the plant's lowered limit is the fault itself, not a limit the controller was
told of. ``DIR/faults.json`` holds ``{"rows": [{"fault", "n", "caught", "crashes",
"safety_violations", "safety_trips", "trips_by_kind", "outcomes", ...}]}`` with one row per
kind; ``DIR/report.html`` shows them. A crash is counted in ``crashes`` and in ``outcomes`` as
``error``; ``n`` counts every episode run, crashed or not; the catch rate is over the episodes
that were judged (not ``error`` or ``sim_error``).
"""

from __future__ import annotations

import os
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ballcatch.atomic import write_json
from ballcatch.config import ScenarioConfig, config_from_dict, config_to_dict
from ballcatch.evaluation.campaign import worker_table
from ballcatch.evaluation.records import Record, RecordSchema
from ballcatch.evaluation.report import write_faults_report
from ballcatch.evaluation.runner import (
    Experiment,
    RunOptions,
    episode_seed,
    in_job_order,
    make_manifest,
    run_experiment,
    throws_source,
)
from ballcatch.evaluation.summary import wilson_interval
from ballcatch.sim.distributions import PAPER
from ballcatch.sim.episode import run_episode
from ballcatch.sim.faults import FAULT_KINDS, FaultKind, draw_fault
from ballcatch.sim.throws import throw_from_dict


@dataclass(frozen=True)
class FaultJob:
    """One episode: the kind, the throw's index and JSON form, the scenario, the episode seed
    and the image source; ``key`` is ``kind/index``."""

    key: str
    fault: str
    index: int
    throw: dict
    config: dict
    seed: int
    perception: str | None


def run_fault_job(job: FaultJob) -> dict:
    """One episode with its fault, as a record; an exception becomes ``outcome`` ``error``
    with its traceback."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    record: dict = {"key": job.key, "fault": job.fault, "index": job.index}
    try:
        cfg = config_from_dict(job.config)
        throw = throw_from_dict(job.throw, f"throw {job.index}")
        fault = None if job.fault == FaultKind.NONE else draw_fault(job.fault, job.seed, cfg)
        episode = run_episode(
            cfg,
            throw,
            seed=job.seed,
            perception=job.perception,
            table=worker_table(cfg),
            faults=fault,
        )
        r = episode.result
        safety = r.safety  # judged in the episode (`ballcatch.sim.safety_judge`)
        record.update(
            outcome=r.outcome,
            strategy=r.strategy,
            safety_violations=safety["violations_judged"],
            safety_tripped=safety["tripped"],
            safety_event=safety["first_event"],
            fault_record=r.fault,
            t_b=r.t_b,
            t_c=r.t_c,
        )
    except Exception as error:  # a crash is a result of the campaign, not its end
        record.update(outcome="error", error=f"{type(error).__name__}: {error}",
                      traceback=traceback.format_exc())  # fmt: skip
    return record


class FaultRecord(Record):
    """A line of ``fault_records.jsonl``: the kind, the throw's index, ``key`` (``kind/index``)
    and the outcome (``error`` for an episode that raised)."""

    key: str
    fault: str
    index: int
    outcome: str


class FaultResult(FaultRecord):
    """A fault record of an episode that ran (`run_fault_job`)."""

    strategy: str
    safety_violations: dict
    safety_tripped: bool
    safety_event: Any = None
    fault_record: Any = None
    t_b: Any = None
    t_c: Any = None


class FaultError(FaultRecord):
    """A fault record of an episode that raised: the exception and its traceback."""

    error: str
    traceback: Any = None


#: What a record of ``fault_records.jsonl`` holds (checked on read).
FAULT_RECORD = RecordSchema(FaultResult, FaultError)


def fault_jobs(
    cfg: ScenarioConfig, n: int, seed: int, perception: str | None, kinds: tuple[str, ...]
) -> list[FaultJob]:
    """Every (kind, throw) of the campaign: the same throws and episode seeds per kind."""
    config = config_to_dict(cfg)
    throws = PAPER.sample(n, seed)
    return [
        FaultJob(f"{kind}/{i}", kind, i, throw.to_dict(), config, episode_seed(seed, i), perception)
        for kind in kinds
        for i, throw in enumerate(throws)
    ]


def summarize_faults(records: list[dict], kinds: tuple[str, ...]) -> dict:
    """``faults.json``: per kind the episodes, catches, crashes, episodes with a safety
    violation judged (``safety_violations``, by check: ``violations_by_check``), episodes in
    which the safety supervisor tripped (``safety_trips``, by the kind of its first event:
    ``trips_by_kind``), the outcomes, and the catch rate (with its Wilson interval) over the judged
    episodes, beside the ``none`` row's."""
    rows = []
    for kind in kinds:
        mine = [r for r in records if r["fault"] == kind]
        judged = [r for r in mine if r["outcome"] not in ("error", "sim_error")]
        caught = sum(r["outcome"] == "caught" for r in mine)
        violations, trips = Counter(), Counter()
        for r in mine:
            if r.get("safety_tripped"):
                trips[(r.get("safety_event") or {}).get("kind", "?")] += 1
            for name, count in (r.get("safety_violations") or {}).items():
                if name not in ("total", "first") and count:
                    violations[name] += 1
        rows.append({
            "fault": kind,
            "n": len(mine),
            "caught": caught,
            "crashes": sum(r["outcome"] == "error" for r in mine),
            "safety_violations": sum(
                bool((r.get("safety_violations") or {}).get("total")) for r in mine
            ),
            "safety_trips": sum(trips.values()),
            "trips_by_kind": dict(trips.most_common()),
            "outcomes": dict(Counter(r["outcome"] for r in mine).most_common()),
            "catch_rate": caught / len(judged) if judged else None,
            "ci95": wilson_interval(caught, len(judged)),
            "violations_by_check": dict(violations),
            "errors": sorted({r["error"] for r in mine if "error" in r})[:5],
        })  # fmt: skip
    base = next((row for row in rows if row["fault"] == FaultKind.NONE), None)
    for row in rows:
        rate, ref = row["catch_rate"], None if base is None else base["catch_rate"]
        row["vs_none"] = None if rate is None or ref is None else round(rate - ref, 6)
    return {"rows": rows}


def _caught(done: dict) -> dict:
    k = sum(r.get("outcome") == "caught" for r in done.values())
    return {"caught": f"{k}/{len(done)}"}


def run_faults(
    out: Path,
    cfg: ScenarioConfig | None = None,
    options: RunOptions | None = None,
    *,
    n: int = 50,
    kinds: tuple[str, ...] = FAULT_KINDS,
    report: bool = True,
) -> dict:
    """Run the fault campaign (module docstring) into ``out``; returns the ``faults.json``
    summary. ``options``: seed (throws, faults), perception, workers, backend, ...
    (`RunOptions`; its ``source`` is not used: the throws are the ``paper`` distribution's);
    ``n``: episodes per kind; ``kinds``: the fault kinds (`ballcatch.sim.faults.FAULT_KINDS`;
    ``none`` is the baseline); ``report``: write ``report.html``.

    Raises:
        ValueError: ``n`` < 1, an unknown kind, or as
            `ballcatch.evaluation.runner.run_experiment`.
        ConfigError: as `ballcatch.evaluation.runner.run_experiment`.
    """
    cfg, o = cfg or ScenarioConfig(), options or RunOptions()
    if n < 1:
        raise ValueError(f"n: must be >= 1, got {n}")
    unknown = [k for k in kinds if k not in FAULT_KINDS]
    if not kinds or unknown:
        raise ValueError(f"kinds: expected some of {', '.join(FAULT_KINDS)}, got {list(kinds)}")
    kinds = tuple(k for k in FAULT_KINDS if k in kinds)  # in the table's order
    manifest = make_manifest("faults", o.seed, cfg, o.perception, throws_source(PAPER), n=n,
                             kinds=list(kinds))  # fmt: skip
    experiment = Experiment("fault_records.jsonl", "key", str, FAULT_RECORD, run_fault_job,
                            "faults", _caught)  # fmt: skip

    def finish(done: dict, every: list[FaultJob]) -> dict:
        summary = summarize_faults(in_job_order(done, every, "key"), kinds)
        summary["campaign"] = {
            "n": n,
            "seed": o.seed,
            "perception": o.perception or cfg.perception.source,
            "distribution": "paper",
            "kinds": list(kinds),
            "backend": o.backend,
        }
        write_json(out / "faults.json", summary)
        if report:
            write_faults_report(out, summary)
        return summary

    def jobs() -> list[FaultJob]:
        return fault_jobs(cfg, n, o.seed, o.perception, kinds)

    return run_experiment(out, experiment, manifest, o, jobs, finish)
