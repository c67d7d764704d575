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
import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ballcatch.atomic import save_figure, write_json
from ballcatch.config import ScenarioConfig, config_to_dict, replace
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
    from ballcatch.evaluation.campaign import Job, episode_fields
    from ballcatch.evaluation.oracle import OracleJob, run_oracle_job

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
    from ballcatch.evaluation.campaign import episode_seed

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
    from ballcatch.evaluation.summary import wilson_interval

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
    from ballcatch.evaluation.summary import _stats

    return {
        "n_per_bin": n_per_bin,
        "speed_edges": list(edges),
        "aim_low": list(AIM_LOW),
        "aim_high": list(AIM_HIGH),
        "descent_deg": list(DESCENT_DEG),
        "bins": bins,
        "default_plan_latency_ms": _stats(latencies),
        "errors": sum("error" in r for r in records),
    }


def plot_envelope(summary: dict, path: Path) -> Path:
    """``envelope.png``: the three shares against the arrival speed, with 95 % intervals."""
    return plot_envelopes({"catch envelope": summary}, path, width=7.0)


def plot_envelopes(summaries: dict[str, dict], path: Path, width: float = 5.5) -> Path:
    """Envelopes of several end effectors (or planners) on the same throws side by side, one
    panel (``width`` inches) per ``summaries`` label (e.g. rigid and compliant)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not summaries:
        raise ValueError("summaries: need at least one envelope")
    fig, axes = plt.subplots(1, len(summaries), figsize=(width * len(summaries), 4), sharey=True,
                             squeeze=False)  # fmt: skip
    for ax, (label, summary) in zip(axes[0], summaries.items(), strict=True):
        _draw_envelope(ax, summary)
        ax.set_title(f"{label}: {summary['n_per_bin']} throws per 0.5 m/s bin", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def _draw_envelope(ax, summary: dict) -> None:
    bins = summary["bins"]
    centre = np.array([(b["speed_low"] + b["speed_high"]) / 2 for b in bins])
    for key, label, color, shift in (
        ("oracle", "catchable (oracle)", "black", 0.0),
        ("default", "caught, default planner", "C0", -0.04),
        ("paper", "caught, the paper's planner", "C3", 0.04),
    ):
        if not any(b[key]["n"] for b in bins):
            continue  # not run (`run_envelope` kinds)
        share = np.array([(b[key].get("share") if key == "oracle" else b[key]["rate"]) or 0.0
                          for b in bins])  # fmt: skip
        ci = np.array([b[key]["ci95"] for b in bins])
        ax.errorbar(centre + shift, 100 * share, yerr=100 * np.abs(ci.T - share), fmt="o-",
                    color=color, capsize=3, label=label)  # fmt: skip
    ax.set_xlabel("arrival speed [m/s]")
    ax.set_ylabel("share of throws [%]")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")


def run_envelope(
    out: Path,
    cfg: ScenarioConfig | None = None,
    n_per_bin: int = 20,
    seed: int = 0,
    perception: str | None = None,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    kinds: tuple[str, ...] = KINDS,
    top_speed: float = SPEED_EDGES[-1],
) -> dict:
    """Measure the envelope (module docstring); returns the summary and writes
    ``envelope.json``, ``envelope.png`` and ``envelope_records.jsonl`` under ``out``.
    ``kinds``: which of `KINDS` to run (the oracle alone answers what the arm can catch, in a
    tenth of the time of the closed-loop episodes); ``top_speed``: the last bin edge, m/s
    (`speed_edges`)."""
    from ballcatch.evaluation.campaign import check_backend, make_manifest, run_directory

    if n_per_bin < 1:
        raise ValueError(f"n_per_bin: must be >= 1, got {n_per_bin}")
    if not kinds or set(kinds) - set(KINDS):
        raise ValueError(f"kinds: expected some of {KINDS}, got {kinds}")
    edges = speed_edges(top_speed)
    check_backend(backend, ray_address)
    cfg = cfg or ScenarioConfig()
    path = out / "envelope_records.jsonl"
    manifest = make_manifest("envelope", seed, cfg, perception, {"source": "envelope bins"},
                             n_per_bin=n_per_bin, top_speed=float(top_speed),
                             kinds=list(kinds))  # fmt: skip
    with run_directory(out, manifest, path):
        return _run_envelope(out, cfg, n_per_bin, seed, perception, workers, backend,
                             ray_address, progress, kinds, edges)  # fmt: skip


def _run_envelope(out, cfg, n_per_bin, seed, perception, workers, backend, ray_address,
                  progress, kinds, edges) -> dict:  # fmt: skip
    from ballcatch.evaluation.campaign import (
        RecordSchema,
        check_resume,
        completed,
        pending,
        stream_records,
    )

    path = out / "envelope_records.jsonl"
    schema = RecordSchema({"key": str, "bin": int, "index": int, "kind": str}, {})
    done = completed(path, "key", str, schema)
    every = _jobs(cfg, n_per_bin, seed, perception, tuple(k for k in KINDS if k in kinds), edges)
    check_resume(path, done, every, "key")
    jobs, attempts = pending(every, done, "key")
    stream_records(path, run_envelope_job, jobs, done, "key", workers or os.cpu_count() or 1,
                   backend, ray_address, progress, len(every), "envelope", None,
                   attempts)  # fmt: skip
    keys = {j.key for j in every}
    records = [r for k, r in done.items() if k in keys]
    summary = summarize_envelope(records, n_per_bin, edges)
    summary["perception"] = perception or cfg.perception.source
    summary["seed"] = seed
    summary["robot"] = cfg.robot.name
    write_json(out / "envelope.json", summary)
    plot_envelope(summary, out / "envelope.png")
    return summary
