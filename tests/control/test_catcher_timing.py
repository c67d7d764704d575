"""No plan is free: the catcher's two timing modes, and planning again after a decline."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from ballcatch.config import ScenarioConfig, replace
from ballcatch.control.catcher import Catcher
from ballcatch.planning.plan import no_catch
from ballcatch.sim.episode import run_episode
from ballcatch.sim.throws import DEFAULT_THROWS


class Wrapped:
    """A planner that takes ``delay`` s of wall time per call, and declines the first
    ``declines`` calls of `plan`."""

    def __init__(self, inner, delay: float = 0.0, declines: int = 0):
        self.inner, self.delay, self.declines = inner, delay, declines
        self.context = inner.context
        self.calls = 0

    def plan(self, prediction, state, previous=None):
        self.calls += 1
        time.sleep(self.delay)
        if self.calls <= self.declines:
            return no_catch(state.t)
        return self.inner.plan(prediction, state, previous=previous)

    def refine_catch(self, prediction, state, plan):
        time.sleep(self.delay)
        return self.inner.refine_catch(prediction, state, plan)


def episode(cfg, table, **wrap):
    def make(cfg_, robot, planner, controller, q_start):
        return Catcher(cfg_, robot, Wrapped(planner, **wrap), controller, q_start)

    return run_episode(cfg, DEFAULT_THROWS["lob"], seed=1, table=table, make_catcher=make)


@pytest.fixture(scope="module")
def short():
    cfg = ScenarioConfig()
    return replace(cfg, catching=replace(cfg.catching, duration=1.2))


def test_with_a_budget_plans_take_effect_after_it_whatever_they_cost(short, lut_table):
    fast = episode(short, lut_table)
    slow = episode(short, lut_table, delay=0.02)  # 20 ms of wall time per call > 10 ms budget
    record = slow.catcher
    assert record.late_plans == len(record.plan_latencies_ms) > 0
    assert min(record.plan_latencies_ms) >= 20.0
    # the content does not depend on the machine: the same plans, the same motion
    assert [p.t_plan for p in record.plans] == [p.t_plan for p in fast.catcher.plans]
    np.testing.assert_array_equal(slow.log, fast.log)
    t_first_decision = record.decisions[0][0]
    assert record.plans[0].t_plan == pytest.approx(t_first_decision + short.planning.budget)


def test_measured_plans_wait_for_their_compute_time_and_late_ones_are_dropped(short, lut_table):
    cfg = replace(short, planning=replace(short.planning, timing="measured"))
    ep = episode(cfg, lut_table, delay=0.03)
    record = ep.catcher
    assert record.late_plans >= 1
    statuses = [status for *_, status in record.decisions]
    assert statuses[0] == "late"  # the first, made for 10 ms ahead, came 30 ms later
    assert record.plans, "a later plan, made for the latency seen, is adopted"
    adopted = [t for t, _, _, status in record.decisions if status == "adopted"]
    assert len(adopted) == len(record.plans)
    for t, plan in zip(adopted, record.plans, strict=True):  # each waited for its computing
        assert plan.t_plan - t >= 0.03
    times = [t for t, *_ in record.decisions]  # one call at a time: none while one computes
    assert all(b - a >= 0.03 - 1e-9 for a, b in itertools.pairwise(times))


def test_a_decline_is_not_final_while_the_ball_is_in_the_air(short, lut_table):
    ep = episode(short, lut_table, declines=2)
    kinds = [kind for _, kind, _, _ in ep.catcher.decisions]
    assert kinds[:3] == ["plan", "retry", "retry"]
    assert [status for *_, status in ep.catcher.decisions][:3] == ["declined"] * 2 + ["adopted"]
    assert ep.catcher.plans and ep.result.retries >= 2
    cfg = replace(short, planning=replace(short.planning, retry_after_decline=False))
    ep = episode(cfg, lut_table, declines=1)
    assert [d[1:] for d in ep.catcher.decisions] == [("plan", "none", "declined")]
    assert not ep.catcher.plans and ep.result.outcome == "no_catch"
