"""The perturbed default throws (`ballcatch.evaluation.perturbed`) and the range clearance a
campaign's summary counts."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.evaluation.perturbed import perturbed, perturbed_defaults, within_ball
from ballcatch.evaluation.summary import summarize
from ballcatch.sim.throws import DEFAULT_THROWS


def test_points_fill_the_ball_uniformly():
    rng = np.random.default_rng(0)
    points = np.array([within_ball(rng, 2.0) for _ in range(4000)])
    r = np.linalg.norm(points, axis=1)
    assert r.max() <= 2.0
    # uniform in the volume: a fraction (r/R)^3 within r; no direction preferred
    assert np.mean(r < 1.0) == pytest.approx(1 / 8, abs=0.02)
    np.testing.assert_allclose(points.mean(axis=0), 0.0, atol=0.06)


def test_each_default_throw_is_moved_within_its_bounds_by_its_seed():
    throws = perturbed_defaults(4, position=1e-3, velocity=1e-2)
    assert [(t.name, t.seed) for t in throws[:4]] == [
        ("lob", 0), ("toss", 0), ("throw", 0), ("lob", 1)
    ]  # fmt: skip
    for t in throws:
        base = DEFAULT_THROWS[t.name]
        assert 0 < np.linalg.norm(t.throw.position - base.position) <= 1e-3
        assert 0 < np.linalg.norm(t.throw.velocity - base.velocity) <= 1e-2
    again = perturbed_defaults(4, position=1e-3, velocity=1e-2)
    for a, b in zip(throws, again, strict=True):  # the same seeds, the same throws
        np.testing.assert_array_equal(a.throw.position, b.throw.position)
    assert len({tuple(t.throw.position) for t in throws}) == len(throws)
    spun = DEFAULT_THROWS["toss"].__class__(
        DEFAULT_THROWS["toss"].position, DEFAULT_THROWS["toss"].velocity,
        {"mass": 0.6}, np.array([0.0, 12.0, 0.0]),
    )  # fmt: skip
    moved = perturbed(spun, np.random.default_rng(1), 1e-3, 0.0)
    assert moved.ball == {"mass": 0.6} and moved.angular_velocity[1] == 12.0
    np.testing.assert_array_equal(moved.velocity, spun.velocity)


@pytest.mark.parametrize("kwargs", [{"n_seeds": 0}, {"position": -1e-3}, {"velocity": -1.0}])
def test_bad_perturbations_are_refused(kwargs):
    with pytest.raises(ValueError):
        perturbed_defaults(**kwargs)


def test_the_summary_counts_plans_that_end_within_their_range_margin():
    def result(clearance, margin=0.0873):
        planning = {"range_margin": margin}
        return {"result": {"outcome": "caught", "strategy": "moving",
                           "range_clearance": clearance, "planning": planning}}  # fmt: skip

    records = [result(0.2), result(0.09), result(0.05), result(0.05, margin=0.0),
               result(None)]  # fmt: skip
    summary = summarize(records)
    assert summary["plans_within_range_margin"] == 1  # 0.05 < 0.0873; with no margin none
    assert summary["range_clearance_rad"] == {"n": 4, "min": 0.05, "median": 0.07}
