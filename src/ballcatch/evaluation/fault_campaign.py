"""The fault campaign: N episodes per fault kind on the same seeded throws, and the fault-free
baseline beside them.

Throw ``i`` is throw ``i`` of the scenario's throw distribution (``paper``) drawn with the
campaign seed, and runs with the episode seed `ballcatch.evaluation.campaign.episode_seed`
(seed, i) under every kind: the ``none`` row is the same throws and seeds without a fault (a
paired baseline), and a fault's parameters are drawn from that episode seed
(`ballcatch.sim.faults.draw_fault`), so a record depends on the throw, the kind and the seed
only, not on the workers or the order.

Records stream to ``DIR/fault_records.jsonl`` (one line per kind and throw, resumed like a
campaign): the outcome, the fault's parameters and what it did, the ground-truth safety judge
(`ballcatch.sim.faults.safety_violations`), or ``error`` with the traceback for an episode that
raised. ``DIR/faults.json`` holds ``{"rows": [{"fault", "n", "caught", "crashes",
"safety_violations", "outcomes", ...}]}`` with one row per kind; ``DIR/report.html`` shows them.
A crash is counted in ``crashes`` and in ``outcomes`` as ``error``; ``n`` counts every episode
run, crashed or not; the catch rate is over the episodes that were judged (not ``error`` or
``sim_error``).
"""

from __future__ import annotations

import json
import os
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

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
        from ballcatch.sim.faults import draw_fault, safety_violations
        from ballcatch.sim.throws import throw_from_dict

        cfg = config_from_dict(job.config)
        throw = throw_from_dict(job.throw, f"throw {job.index}")
        fault = None if job.fault == FaultKind.NONE else draw_fault(job.fault, job.seed, cfg)
        episode = run_episode(
            cfg, throw, seed=job.seed, perception=job.perception, table=_table(cfg), faults=fault
        )
        r = episode.result
        robot = _robot(cfg)
        record.update(
            outcome=r["outcome"],
            strategy=r["strategy"],
            safety_violations=safety_violations(episode.log, robot, cfg),
            fault_record=r.get("fault"),
            t_b=r["t_b"],
            t_c=r["t_c"],
        )
    except Exception as error:  # a crash is a result of the campaign, not its end
        record.update(outcome="error", error=f"{type(error).__name__}: {error}",
                      traceback=traceback.format_exc())  # fmt: skip
    return record


_ROBOTS: dict = {}


def _robot(cfg: ScenarioConfig):
    """The plant's robot of the scenario (end effector included), cached per process."""
    from ballcatch.robot import robot_from_config
    from ballcatch.robot.mount import with_end_effector

    key = repr(cfg.robot)
    if key not in _ROBOTS:
        _ROBOTS[key] = with_end_effector(robot_from_config(cfg.robot), cfg.robot)
    return _ROBOTS[key]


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
    violation, the outcomes, and the catch rate (with its Wilson interval) over the judged
    episodes, beside the ``none`` row's."""
    from ballcatch.evaluation.summary import wilson_interval

    rows = []
    for kind in kinds:
        mine = [r for r in records if r["fault"] == kind]
        judged = [r for r in mine if r["outcome"] not in ("error", "sim_error")]
        caught = sum(r["outcome"] == "caught" for r in mine)
        violations = Counter()
        for r in mine:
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
) -> dict:
    """Run the fault campaign (module docstring) into ``out``; returns the ``faults.json``
    summary. ``kinds``: the fault kinds (`ballcatch.sim.faults.FAULT_KINDS`; ``none`` is the
    baseline)."""
    from ballcatch.evaluation.campaign import check_resume, completed, stream_records

    if n < 1:
        raise ValueError(f"n: must be >= 1, got {n}")
    unknown = [k for k in kinds if k not in FAULT_KINDS]
    if not kinds or unknown:
        raise ValueError(f"kinds: expected some of {', '.join(FAULT_KINDS)}, got {list(kinds)}")
    kinds = tuple(k for k in FAULT_KINDS if k in kinds)  # in the table's order
    cfg = cfg or ScenarioConfig()
    out.mkdir(parents=True, exist_ok=True)
    path = out / "fault_records.jsonl"
    done = completed(path, "key", str)
    every = fault_jobs(cfg, n, seed, perception, kinds)
    check_resume(path, done, every, "key")
    jobs = [j for j in every if j.key not in done]

    def caught(done: dict) -> dict:
        k = sum(r.get("outcome") == "caught" for r in done.values())
        return {"caught": f"{k}/{len(done)}"}

    stream_records(path, run_fault_job, jobs, done, "key", workers or os.cpu_count() or 1,
                   "local", None, progress, len(every), "faults", caught)  # fmt: skip
    keys = {j.key for j in every}
    records = [done[j.key] for j in every if j.key in keys and j.key in done]
    summary = summarize_faults(records, kinds)
    summary["campaign"] = {
        "n": n,
        "seed": seed,
        "perception": perception or cfg.perception.source,
        "distribution": "paper",
        "kinds": list(kinds),
    }
    (out / "faults.json").write_text(json.dumps(summary, indent=2) + "\n")
    if report:
        from ballcatch.evaluation.report import write_faults_report

        write_faults_report(out, summary)
    return summary
