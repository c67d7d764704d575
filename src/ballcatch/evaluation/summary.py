"""A campaign's summary: catch rates with Wilson intervals, outcomes, failure reasons, and the
statistics of prediction errors, plan latencies, settle times and safety events."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from ballcatch.planning.plan import RANGE_TOLERANCE
from ballcatch.sim.judge import OUTCOMES


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> list[float]:
    """The Wilson score interval [low, high] of a binomial proportion (95 % by default);
    [0, 1] for n = 0."""
    if n == 0:
        return [0.0, 1.0]
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    low, high = centre - half, centre + half
    return [0.0 if low < 1e-12 else low, 1.0 if high > 1.0 - 1e-12 else high]


def stats(values: list[float]) -> dict | None:
    """``n``, ``median``, ``p95``, ``max`` and ``mean`` of some values (None for none)."""
    if not values:
        return None
    a = np.asarray(values, dtype=float)
    return {
        "n": int(a.size),
        "median": float(np.median(a)),
        "p95": float(np.percentile(a, 95)),
        "max": float(a.max()),
        "mean": float(a.mean()),
    }


def _settle_stats(values: list[float], caught: int) -> dict:
    """`stats` of the caught episodes' settle times (s; None without any) and how many caught
    episodes have none (``caught_unsettled``; results without the field count there)."""
    empty = dict.fromkeys(("median", "p95", "max", "mean"))
    return {**(stats(values) or {"n": 0, **empty}), "caught_unsettled": caught - len(values)}


def failure_reason(result: dict) -> str:
    """A short reason for an episode that was not caught."""
    outcome = result["outcome"]
    details = result.get("details", {})
    trip = details.get("safety_trip")
    if trip is not None:  # the supervisor's protective stop took over
        return f"{outcome.replace('_', ' ')}: safety stop ({trip['kind']})"
    if outcome == "no_catch":
        reason = details.get("no_catch_reason", "planner declined")
        rejections = result.get("rejections") or {}
        if reason == "planner declined" and rejections:
            # the most common kind of rejection of each strategy's candidates; a label is
            # "<strategy> <limit>[ of jointN]" (`ballcatch.planning.plan.Rejection.label`)
            by_strategy: dict[str, dict[str, int]] = {}
            for label, n in rejections.items():
                strategy, _, kind = label.partition(" ")
                by_strategy.setdefault(strategy, {})[kind] = n
            parts = [f"{strategy} {max(kinds, key=kinds.get)}"
                     for strategy, kinds in by_strategy.items()]  # fmt: skip
            return "no catch: " + "; ".join(parts)
        return f"no catch: {reason}"
    if outcome == "dropped":
        if (
            details.get("ball_on_floor_at_end") is False
            and details.get("final_relative_speed", 1) < 0.3
        ):
            return "dropped: still moving on the plate at the end"
        return "dropped: rolled off the plate"
    return outcome.replace("_", " ")


def within_range_margin(results: list[dict]) -> int:
    """How many results' final plans come within their planner's range margin of a joint's
    range end from the catch on (``range_clearance`` below ``planning.range_margin``,
    `ballcatch.config.PlanningConfig`): none should; results without the fields count as
    keeping it."""
    count = 0
    for r in results:
        clearance = r.get("range_clearance")
        margin = r.get("planning", {}).get("range_margin", 0.0)
        count += clearance is not None and clearance < margin - RANGE_TOLERANCE
    return count


def summarize(records: list[dict]) -> dict:
    """The summary of a campaign's records (`ballcatch.evaluation.campaign`)."""
    results = [r["result"] for r in records if "result" in r]
    errors = [r for r in records if "error" in r]
    # an episode whose physics MuJoCo could not keep (it reset an unstable state) has no
    # verdict: counted apart, never in the catch rate
    sim_errors = sum(r["outcome"] == "sim_error" for r in results)
    results = [r for r in results if r["outcome"] != "sim_error"]
    n = len(results)
    caught = sum(r["outcome"] == "caught" for r in results)
    by_strategy = {}
    names = [*sorted({r["strategy"] for r in results} - {"none"}), "none"]
    for strategy in names:
        group = [r for r in results if r["strategy"] == strategy]
        k = sum(r["outcome"] == "caught" for r in group)
        by_strategy[strategy] = {
            "n": len(group),
            "caught": k,
            "catch_rate": k / len(group) if group else None,
            "catch_rate_ci95": wilson_interval(k, len(group)),
        }
    outcomes = {name: sum(r["outcome"] == name for r in results) for name in OUTCOMES}
    outcomes["sim_error"] = sim_errors
    reasons = Counter(failure_reason(r) for r in results if r["outcome"] != "caught")
    errors_m = [r["prediction_error_at_catch"] for r in results
                if r.get("prediction_error_at_catch") is not None]  # fmt: skip
    latencies = [x for r in results for x in r.get("plan_latencies_ms") or []]
    if not latencies:  # results written before every call's latency was kept
        latencies = [r["plan_latency_ms"] for r in results if r.get("plan_latency_ms") is not None]
    first_latencies = [r["plan_latency_ms"] for r in results
                       if r.get("plan_latency_ms") is not None]  # fmt: skip
    caught_results = [r for r in results if r["outcome"] == "caught"]
    settle = [r["settle_time_s"] for r in caught_results if r.get("settle_time_s") is not None]
    safety = Counter()
    for r in results:  # the period counts (the supervisor's record is per episode)
        counts = r.get("safety", {}).items()
        safety.update({k: v for k, v in counts if isinstance(v, int) and not isinstance(v, bool)})
    episodes_with = {
        key: sum(1 for r in results if r.get("safety", {}).get(key, 0) > 0)
        for key in ("torque_saturation_periods", "joint_limit_approach_periods", "violations")
    }
    clearances = [r["range_clearance"] for r in results if r.get("range_clearance") is not None]
    # the balls the plate met (it touched them): caught, dropped or bounced off after it
    met = sum(outcomes[name] for name in ("caught", "dropped", "bounced_off"))
    return {
        "n": n,
        "caught": caught,
        "catch_rate": caught / n if n else None,
        "catch_rate_ci95": wilson_interval(caught, n),
        "met": met,
        "caught_of_met": caught / met if met else None,
        "caught_of_met_ci95": wilson_interval(caught, met),
        "episodes_with_bounces": sum(1 for r in results if r.get("bounces", 0) > 0),
        "recatches": sum(r.get("recatches", 0) for r in results),
        "by_strategy": by_strategy,
        "outcomes": outcomes,
        "failure_reasons": dict(reasons.most_common()),
        "errors": len(errors),
        "sim_errors": sim_errors,
        "prediction_error_at_catch_m": stats(errors_m),
        "plan_latency_ms": stats(latencies),
        "first_plan_latency_ms": stats(first_latencies),
        "settle_time_s": _settle_stats(settle, len(caught_results)),
        "range_clearance_rad": {
            "n": len(clearances),
            "min": min(clearances) if clearances else None,
            "median": float(np.median(clearances)) if clearances else None,
        },
        "plans_within_range_margin": within_range_margin(results),
        "late_plans": sum(r.get("late_plans", 0) for r in results),
        "planned_after_a_decline": sum(
            1 for r in results if r.get("first_decision") == "none" and r["strategy"] != "none"
        ),
        "episodes_with_late_plans": sum(1 for r in results if r.get("late_plans", 0) > 0),
        "safety_periods": dict(safety),
        "safety_trips": sum(1 for r in results if r.get("safety", {}).get("tripped")),
        "episodes_with_safety_events": episodes_with,
    }
