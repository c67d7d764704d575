"""The catch envelope: what share of the throws at each arrival speed this arm can catch at all
(the oracle), and what the paper's planner and the default planner catch in the closed loop.

Throws arrive at the catch region (x 0.45-0.6 m, y 0-0.4 m, z 0.7-1.1 m) descending at
20-70 degrees along -y (heading within 10 degrees), after 0.5-0.9 s of flight, with speeds
drawn uniformly in 0.5 m/s bins from 2.5 to 6.5 m/s (`bin_distribution`). Each throw gets the
oracle's verdict (`ballcatch.evaluation.oracle`) and two closed-loop episodes with the same
seed: one with ``[planning] strategy_set = "paper"``, one with the scenario's planner. Per bin
``envelope.json`` holds the three shares with their Wilson intervals, how many the default
planner planned, and the reasons of the throws not caught (the oracle's binding limit, a
planner's declines by their binding limit, drops); ``envelope.png`` draws them against speed.
Records stream to ``envelope_records.jsonl`` so that an interrupted run resumes.
"""

from __future__ import annotations

import itertools
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ballcatch.atomic import write_json
from ballcatch.config import ScenarioConfig, config_to_dict, replace
from ballcatch.evaluation.campaign import Job, episode_fields
from ballcatch.evaluation.envelope_figure import plot_envelope, plot_envelopes
from ballcatch.evaluation.oracle import OracleJob, run_oracle_job
from ballcatch.evaluation.records import Record, RecordSchema
from ballcatch.evaluation.runner import (
    Experiment,
    RunOptions,
    episode_seed,
    make_manifest,
    run_experiment,
)
from ballcatch.evaluation.summary import stats, wilson_interval
from ballcatch.sim.distributions import ThrowDistribution

SPEED_EDGES = tuple(np.round(np.arange(2.5, 6.51, 0.5), 2))
AIM_LOW, AIM_HIGH = (0.45, 0.0, 0.7), (0.6, 0.4, 1.1)
DESCENT_DEG = (20.0, 70.0)
KINDS = ("oracle", "paper", "default")


def bin_distribution(low: float, high: float) -> ThrowDistribution:
    """Throws arriving at the catch region at speeds in [low, high) m/s (module docstring)."""
    return ThrowDistribution(
        name=f"envelope {low:.1f}-{high:.1f} m/s",
        kind="arrival",
        aim_low=AIM_LOW,
        aim_high=AIM_HIGH,
        flight_time=(0.5, 0.9),
        speed=(low, high),
        descent_deg=DESCENT_DEG,
        heading_deg=10.0,
    )


def speed_edges(top: float = SPEED_EDGES[-1]) -> tuple[float, ...]:
    """Bin edges from 2.5 m/s in 0.5 m/s steps up to ``top`` (m/s; the default bins end at
    6.5, what a person throws; a faster arm needs more to find its limit)."""
    if not (top >= 3.0 and float(top * 2).is_integer()):
        raise ValueError(f"top speed: must be a multiple of 0.5 m/s >= 3, got {top}")
    return tuple(np.round(np.arange(2.5, top + 0.01, 0.5), 2))


def envelope_throws(
    n_per_bin: int, seed: int, edges: tuple[float, ...] = SPEED_EDGES
) -> list[tuple[int, int, object]]:
    """(bin index, index within the bin, throw) for every bin, seeded per bin and throw (the
    first bins' throws do not depend on how many bins follow)."""
    throws = []
    for b, (low, high) in enumerate(itertools.pairwise(edges)):
        for i, throw in enumerate(bin_distribution(low, high).sample(n_per_bin, seed + 1000 * b)):
            throws.append((b, i, throw))
    return throws


@dataclass(frozen=True)
class EnvelopeJob:
    """One measurement: throw ``index`` of bin ``bin``, for the oracle or a planner."""

    key: str
    bin: int
    index: int
    kind: str
    throw: dict
    config: dict
    seed: int
    perception: str | None


def run_envelope_job(job: EnvelopeJob) -> dict:
    """The oracle's verdict or a closed-loop outcome of one throw, as a record."""
    base = {"key": job.key, "bin": job.bin, "index": job.index, "kind": job.kind}
    if job.kind == "oracle":
        record = run_oracle_job(OracleJob(job.index, job.throw, job.config, False, job.seed))
        if "error" in record:
            return {**base, "error": record["error"]}
        return {**base, "catchable": record["catchable"], "strategy": record["strategy"],
                "reason": record["reason"], "margin": record["margin"]}  # fmt: skip
    fields, r = episode_fields(Job(job.index, job.throw, job.config, job.seed, job.perception))
    if "error" in fields:
        return {**base, **fields}
    return {
        **base,
        **fields,
        "planned": r["strategy"] != "none",
        "rejections": r["rejections"],
        "plan_latencies_ms": r["plan_latencies_ms"],
        "late_plans": r["late_plans"],
    }


def _jobs(
    cfg: ScenarioConfig, n_per_bin: int, seed: int, perception: str | None,
    kinds: tuple[str, ...] = KINDS, edges: tuple[float, ...] = SPEED_EDGES,
) -> list:  # fmt: skip
    configs = {
        "oracle": config_to_dict(cfg),
        "default": config_to_dict(cfg),
        "paper": config_to_dict(
            replace(
                cfg,
                planning=replace(cfg.planning, strategy_set="paper", strategies=()),
            )
        ),
    }
    jobs = []
    for b, i, throw in envelope_throws(n_per_bin, seed, edges):
        episode = episode_seed(seed, 1000 * b + i)
        for kind in kinds:
            key = f"{b}/{i}/{kind}"
            jobs.append(
                EnvelopeJob(key, b, i, kind, throw.to_dict(), configs[kind], episode, perception)
            )
    return jobs


def summarize_envelope(
    records: list[dict], n_per_bin: int, edges: tuple[float, ...] = SPEED_EDGES
) -> dict:
    """``envelope.json``: per bin the oracle's catchable share and both planners' catch rates
    with Wilson intervals, the default planner's planned share, and the reasons of what was
    not caught."""
    bins = []
    for b, (low, high) in enumerate(itertools.pairwise(edges)):
        mine = [r for r in records if r["bin"] == b and "error" not in r]
        row: dict = {"speed_low": low, "speed_high": high}
        oracle = [r for r in mine if r["kind"] == "oracle"]
        k = sum(r["catchable"] for r in oracle)
        row["oracle"] = {"n": len(oracle), "catchable": k,
                         "share": k / len(oracle) if oracle else None,
                         "ci95": wilson_interval(k, len(oracle)),
                         "reasons": dict(Counter(r["reason"] for r in oracle
                                                 if not r["catchable"]).most_common())}  # fmt: skip
        catchable = {r["index"] for r in oracle if r["catchable"]}
        for kind in ("paper", "default"):
            group = [r for r in mine if r["kind"] == kind and r["outcome"] != "sim_error"]
            caught = sum(r["outcome"] == "caught" for r in group)
            planned = sum(r["planned"] for r in group)
            of_catchable = [r for r in group if r["index"] in catchable]
            row[kind] = {
                "n": len(group),
                "caught": caught,
                "rate": caught / len(group) if group else None,
                "ci95": wilson_interval(caught, len(group)),
                "planned": planned,
                "planned_of_catchable": sum(r["planned"] for r in of_catchable),
                "caught_of_planned": sum(r["outcome"] == "caught" for r in group if r["planned"]),
                "outcomes": dict(Counter(r["outcome"] for r in group).most_common()),
                "late_plans": sum(r["late_plans"] for r in group),
                "sim_errors": sum(r["kind"] == kind and r["outcome"] == "sim_error" for r in mine),
                "reasons": dict(
                    Counter(
                        r.get("reason", "") for r in group if r["outcome"] != "caught"
                    ).most_common()
                ),
            }
        bins.append(row)
    latencies = [x for r in records if r.get("kind") == "default"
                 for x in r.get("plan_latencies_ms", [])]  # fmt: skip
    return {
        "n_per_bin": n_per_bin,
        "speed_edges": list(edges),
        "aim_low": list(AIM_LOW),
        "aim_high": list(AIM_HIGH),
        "descent_deg": list(DESCENT_DEG),
        "bins": bins,
        "default_plan_latency_ms": stats(latencies),
        "errors": sum("error" in r for r in records),
    }


class EnvelopeRecord(Record):
    """A line of ``envelope_records.jsonl``: throw ``index`` of bin ``bin`` for ``kind``."""

    key: str
    bin: int
    index: int
    kind: str


class EnvelopeResult(EnvelopeRecord):
    """An envelope record of a measurement that ran: the oracle's verdict (``catchable``,
    ``strategy``, ``reason``, ``margin``) or a planner's episode (`run_envelope_job`)."""

    catchable: Any = None
    strategy: Any = None
    reason: Any = None
    margin: Any = None
    outcome: Any = None
    planned: Any = None
    rejections: Any = None
    plan_latencies_ms: Any = None
    late_plans: Any = None


class EnvelopeError(EnvelopeRecord):
    """An envelope record of a measurement that raised: the traceback."""

    error: str


ENVELOPE_RECORD = RecordSchema(EnvelopeResult, EnvelopeError)


def run_envelope(
    out: Path,
    cfg: ScenarioConfig | None = None,
    options: RunOptions | None = None,
    *,
    n_per_bin: int = 20,
    kinds: tuple[str, ...] = KINDS,
    top_speed: float = SPEED_EDGES[-1],
) -> dict:
    """Measure the envelope (module docstring); returns the summary and writes
    ``envelope.json``, ``envelope.png`` and ``envelope_records.jsonl`` under ``out`` (a run
    directory: `ballcatch.evaluation.runner`). ``options``: seed, perception, workers,
    backend, ... (`RunOptions`; its ``source`` is not used: the throws are the bins');
    ``kinds``: which of `KINDS` to run (the oracle alone answers what the arm can catch, in a
    tenth of the time of the closed-loop episodes); ``top_speed``: the last bin edge, m/s
    (`speed_edges`).

    Raises:
        ValueError: ``n_per_bin`` < 1, an unknown kind, a bad top speed, or as
            `ballcatch.evaluation.runner.run_experiment`.
        ConfigError: as `ballcatch.evaluation.runner.run_experiment`.
    """
    cfg, o = cfg or ScenarioConfig(), options or RunOptions()
    if n_per_bin < 1:
        raise ValueError(f"n_per_bin: must be >= 1, got {n_per_bin}")
    if not kinds or set(kinds) - set(KINDS):
        raise ValueError(f"kinds: expected some of {KINDS}, got {kinds}")
    edges = speed_edges(top_speed)
    manifest = make_manifest("envelope", o.seed, cfg, o.perception, {"source": "envelope bins"},
                             n_per_bin=n_per_bin, top_speed=float(top_speed),
                             kinds=list(kinds))  # fmt: skip
    experiment = Experiment("envelope_records.jsonl", "key", str, ENVELOPE_RECORD,
                            run_envelope_job, "envelope")  # fmt: skip
    ordered = tuple(k for k in KINDS if k in kinds)

    def finish(done: dict, every: list[EnvelopeJob]) -> dict:
        keys = {j.key for j in every}
        records = [r for k, r in done.items() if k in keys]
        summary = summarize_envelope(records, n_per_bin, edges)
        summary["perception"] = o.perception or cfg.perception.source
        summary["seed"] = o.seed
        summary["robot"] = cfg.robot.name
        write_json(out / "envelope.json", summary)
        plot_envelope(summary, out / "envelope.png")
        return summary

    return run_experiment(out, experiment, manifest, o,
                          lambda: _jobs(cfg, n_per_bin, o.seed, o.perception, ordered, edges),
                          finish)  # fmt: skip


__all__ = [
    "ENVELOPE_RECORD",
    "KINDS",
    "SPEED_EDGES",
    "EnvelopeJob",
    "bin_distribution",
    "envelope_throws",
    "plot_envelope",
    "plot_envelopes",
    "run_envelope",
    "run_envelope_job",
    "speed_edges",
    "summarize_envelope",
]
