"""What one episode's ``result.json`` holds, as a frozen value (docs/catching.md lists the
fields).

`EpisodeResult.to_dict` is the record written (its keys in this order; ``link`` and ``fault``
only for an episode that had them); `EpisodeResult.from_dict` reads one back.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class EpisodeResult:
    """One episode's result.

    Attributes:
        outcome: the judge's verdict (`ballcatch.sim.judge.OUTCOMES`).
        settle_time_s: s from the contact that held to the ball settled; None if it did not.
        strategy: the final plan's strategy, ``"none"`` without a plan.
        contacts: the final plan's contacts (`Contact.to_dict`), in time order.
        t_a, t_b: when the estimator triggered and predicted, s (None: never).
        t_r: the first planned rebound's time, s; t_c, t_d: the catch and the end of the
            damping, s (None without a plan or such a contact).
        range_clearance: the final plan's joint-range clearance, rad.
        prediction_error_at_catch: m, the estimator's last prediction against the true ball
            at the first contact; ``..._final``: that of the last plan adopted before it.
        plan_latency_ms, plan_latency_max_ms, plan_latencies_ms: the planner's latencies, ms.
        late_plans, plans, replans, retries, bounces, recatches: counts of the controller
            side's record.
        first_decision: the first decision's strategy (``"none"``: none made).
        safety: safety counts, the supervisor's record and the judged violations.
        details: the judge's details (contacts, the final state, reasons).
        seed: the episode seed; perception: the image source; estimator: its name.
        planning: the planning settings the planner ran with.
        throw: the throw's release state (its ``ball`` overrides left out).
        rejections: the first decision's rejected candidates, counted per reason.
        link: the tracker link's counters (None: no link).
        fault: the fault injected and what it did (None: no fault).
    """

    outcome: str
    settle_time_s: float | None
    strategy: str
    contacts: list[dict]
    t_a: float | None
    t_b: float | None
    t_r: float | None
    t_c: float | None
    t_d: float | None
    range_clearance: float | None
    prediction_error_at_catch: float | None
    prediction_error_at_catch_final: float | None
    plan_latency_ms: float | None
    plan_latency_max_ms: float | None
    plan_latencies_ms: list[float]
    late_plans: int
    plans: int
    replans: int
    retries: int
    bounces: int
    recatches: int
    first_decision: str
    safety: dict
    details: dict
    seed: int
    perception: str
    estimator: str
    planning: dict
    throw: dict
    rejections: dict[str, int]
    link: dict | None = None
    fault: dict | None = None

    def to_dict(self) -> dict[str, Any]:
        """The ``result.json`` record: every field in order, ``link`` and ``fault`` only when
        set (the values themselves, not copies)."""
        record = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for optional in ("link", "fault"):
            if record[optional] is None:
                del record[optional]
        return record

    @classmethod
    def from_dict(cls, record: dict[str, Any]) -> EpisodeResult:
        """The result of a ``result.json`` record (`to_dict`'s).

        Raises:
            ValueError: a field missing or one this type does not know.
        """
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = [k for k in record if k not in names]
        if unknown:
            raise ValueError(f"result: unknown field(s) {', '.join(map(repr, unknown))}")
        missing = [f.name for f in dataclasses.fields(cls) if f.name not in record and
                   f.default is dataclasses.MISSING]  # fmt: skip
        if missing:
            raise ValueError(f"result: missing field(s) {', '.join(map(repr, missing))}")
        return cls(**record)
