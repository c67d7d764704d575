"""The fault campaign: N episodes per fault kind on the same seeded throws, and the fault-free
baseline beside them.

Throw ``i`` is throw ``i`` of the scenario's throw distribution (``paper``) drawn with the
campaign seed, and runs with the episode seed `ballcatch.evaluation.campaign.episode_seed`
(seed, i) under every kind: the ``none`` row is the same throws and seeds without a fault (a
paired baseline), and a fault's parameters are drawn from that episode seed
(`ballcatch.sim.faults.draw_fault`), so a record depends on the throw, the kind and the seed
only, not on the workers or the order.

The campaign directory is a run directory like a campaign's
(`ballcatch.evaluation.campaign.run_directory`): ``DIR/manifest.json`` (kind ``faults``, the
seed, the ``paper`` distribution, the scenario's hash, the perception; ``extent``: n and the
kinds) that a resume must match, ``DIR/.lock`` held for the run (a second run on the directory
is refused), the records validated on read (a torn last line is cut), an episode that raised
retried once on resume, and every output written atomically.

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

from ballcatch.atomic import write_json
from ballcatch.config import ScenarioConfig, config_from_dict, config_to_dict
from ballcatch.sim.faults import FAULT_KINDS, FaultKind

_TABLE = None  # the look-up table, loaded once per worker process
_TABLE_KEY = None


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


def _table(cfg: ScenarioConfig):
    global _TABLE, _TABLE_KEY
    from ballcatch.planning.lut import GridSpec, load_or_build
    from ballcatch.robot import robot_from_config

    grid = GridSpec.from_config(cfg)
    if _TABLE is None or _TABLE_KEY != (grid, cfg.robot.name):
        _TABLE = load_or_build(robot_from_config(cfg.robot), grid, progress=False)
        _TABLE_KEY = (grid, cfg.robot.name)
    return _TABLE


def run_fault_job(job: FaultJob) -> dict:
    """One episode with its fault, as a record; an exception becomes ``outcome`` ``error``
    with its traceback."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    record: dict = {"key": job.key, "fault": job.fault, "index": job.index}
    try:
        from ballcatch.sim.episode import run_episode
        from ballcatch.sim.faults import draw_fault
        from ballcatch.sim.throws import throw_from_dict

        cfg = config_from_dict(job.config)
        throw = throw_from_dict(job.throw, f"throw {job.index}")
        fault = None if job.fault == FaultKind.NONE else draw_fault(job.fault, job.seed, cfg)
        episode = run_episode(
            cfg, throw, seed=job.seed, perception=job.perception, table=_table(cfg), faults=fault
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


def _schema():
    """What a record of ``fault_records.jsonl`` must hold (checked on read: `completed`)."""
    from ballcatch.evaluation.campaign import RecordSchema

    return RecordSchema(
        {"key": str, "fault": str, "index": int, "outcome": str},
        {"strategy": str, "safety_violations": dict, "safety_tripped": bool},
    )


def fault_jobs(
    cfg: ScenarioConfig, n: int, seed: int, perception: str | None, kinds: tuple[str, ...]
) -> list[FaultJob]:
    """Every (kind, throw) of the campaign: the same throws and episode seeds per kind."""
    from ballcatch.evaluation.campaign import episode_seed
    from ballcatch.sim.distributions import PAPER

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
    from ballcatch.evaluation.summary import wilson_interval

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


def run_faults(
    out: Path,
    cfg: ScenarioConfig | None = None,
    n: int = 50,
    seed: int = 0,
    perception: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    kinds: tuple[str, ...] = FAULT_KINDS,
    report: bool = True,
    backend: str = "local",
    ray_address: str | None = None,
) -> dict:
    """Run the fault campaign (module docstring) into ``out``; returns the ``faults.json``
    summary. ``kinds``: the fault kinds (`ballcatch.sim.faults.FAULT_KINDS`; ``none`` is the
    baseline); ``backend``, ``ray_address``: as for `ballcatch.evaluation.campaign.run_campaign`.

    Raises:
        ConfigError: (``--out``) another run's directory, or one whose lock is held;
            (``--backend``, ``--ray-address``) as `check_backend`.
    """
    from ballcatch.evaluation.campaign import (
        check_backend,
        make_manifest,
        run_directory,
        throws_source,
    )
    from ballcatch.sim.distributions import PAPER

    if n < 1:
        raise ValueError(f"n: must be >= 1, got {n}")
    if workers is not None and workers < 1:
        raise ValueError(f"workers: must be >= 1, got {workers}")
    unknown = [k for k in kinds if k not in FAULT_KINDS]
    if not kinds or unknown:
        raise ValueError(f"kinds: expected some of {', '.join(FAULT_KINDS)}, got {list(kinds)}")
    kinds = tuple(k for k in FAULT_KINDS if k in kinds)  # in the table's order
    check_backend(backend, ray_address)
    cfg = cfg or ScenarioConfig()
    path = out / "fault_records.jsonl"
    manifest = make_manifest("faults", seed, cfg, perception, throws_source(PAPER), n=n,
                             kinds=list(kinds))  # fmt: skip
    with run_directory(out, manifest, path):
        return _run_faults(out, cfg, n, seed, perception, workers, progress, kinds, report,
                           backend, ray_address)  # fmt: skip


def _run_faults(out, cfg, n, seed, perception, workers, progress, kinds, report, backend,
                ray_address) -> dict:  # fmt: skip
    from ballcatch.evaluation.campaign import check_resume, completed, pending, stream_records

    path = out / "fault_records.jsonl"
    done = completed(path, "key", str, _schema())
    every = fault_jobs(cfg, n, seed, perception, kinds)
    check_resume(path, done, every, "key")
    jobs, attempts = pending(every, done, "key")

    def caught(done: dict) -> dict:
        k = sum(r.get("outcome") == "caught" for r in done.values())
        return {"caught": f"{k}/{len(done)}"}

    stream_records(path, run_fault_job, jobs, done, "key", workers or os.cpu_count() or 1,
                   backend, ray_address, progress, len(every), "faults", caught,
                   attempts)  # fmt: skip
    records = [done[j.key] for j in every if j.key in done]
    summary = summarize_faults(records, kinds)
    summary["campaign"] = {
        "n": n,
        "seed": seed,
        "perception": perception or cfg.perception.source,
        "distribution": "paper",
        "kinds": list(kinds),
        "backend": backend,
    }
    write_json(out / "faults.json", summary)
    if report:
        from ballcatch.evaluation.report import write_faults_report

        write_faults_report(out, summary)
    return summary
