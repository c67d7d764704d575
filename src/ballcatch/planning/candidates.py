"""Candidate contact times along a predicted flight, and the paper's selection of catch points
by w_j + w_d from the look-up table (III-C.2: "the ten points with the highest combined value")."""

from __future__ import annotations

import numpy as np

from ballcatch.estimation.prediction import BallPrediction
from ballcatch.planning.strategy import PlanningContext
from ballcatch.robot.kinematics import Array


def candidate_times(
    ctx: PlanningContext, prediction: BallPrediction, t_now: float, step: float | None = None
) -> Array:
    """Times (s) at which first contacts are looked for: every ``step`` (default
    ``candidate_step``) from ``min_lead_time`` after now over the ``horizon``, within what the
    prediction covers."""
    s = ctx.settings
    t0 = t_now + s.min_lead_time
    times = np.arange(t0, t0 + s.horizon, step or s.candidate_step)
    horizon = getattr(prediction, "horizon", None)  # a drag prediction covers a horizon
    return times if horizon is None else times[times <= prediction.t0 + horizon - 1e-9]


def best_scored(
    ctx: PlanningContext, times: Array, p_plate: Array, normals: Array, count: int | None = None
) -> tuple[Array, Array]:
    """The paper's candidates: indices of the ``count`` (default ``candidates``) plate poses
    with the highest tabulated w_j + w_d inside the catch region, best first, at least
    ``candidate_spacing`` apart in time, and their scores."""
    s = ctx.settings
    count = s.candidates if count is None else count
    inside = ctx.inside_region(p_plate)
    scores = np.zeros(len(times))
    if inside.any():
        scores[inside] = ctx.table.lookup(p_plate[inside], normals[inside])
    chosen: list[int] = []
    for i in np.argsort(-scores, kind="stable"):
        if scores[i] <= 0.0 or len(chosen) == count:
            break
        if all(abs(times[i] - times[j]) >= s.candidate_spacing for j in chosen):
            chosen.append(int(i))
    index = np.array(chosen, dtype=int)
    return index, scores[index]
