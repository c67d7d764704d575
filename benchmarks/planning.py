"""Planning benchmark: the selection criteria from the tables against exact evaluation, and the
latency and outcome of the closed loop's planning calls.

Prints the time to load the cached look-up table, to look up w_j + w_d for 1 and for 100
candidate catch points, and to evaluate it exactly (analytic IK over all solutions, Jacobian and
inertia), and the ratio; then the latency (median, 95th percentile, worst; one core) and outcome
of the planning calls the closed loop makes (`planning_cases`: the first plan at t_b, a re-plan
in flight, the catch re-planned after a rebound) on the envelope's throws, 2.5-6.5 m/s, for the
default planner (target: p95 <= 10 ms, worst <= 25 ms) and the first plan of the paper's.
Writes ``out/bench/planning.json``. The table is built first if the
cache has none (about 20 s on 2 cores; that build time is printed too).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from common import per_call_us, write_report

from ballcatch.config import replace
from ballcatch.planning.lut import (
    ManipulabilityModel,
    ManipulabilityTable,
    exact_score,
    load_or_build,
    plate_rotation,
    table_path,
    tilt_normal,
)
from ballcatch.robot import load_robot

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "planning.json"


def planning_cases(robot, table, n: int, seed: int = 0) -> dict[str, list]:
    """The planning calls of the closed loop, on the envelope's throws (n per speed bin) with
    their true flights: the first plan at t_b from the ready pose at rest; a re-plan in flight
    0.1 s later from the robot moving along the first plan, from a prediction 1 cm and 2 cm/s
    off; and the catch re-planned after a rebound from a prediction of the flight after it
    (1 cm and 5 cm/s off), ``rebound_settle`` after the ball left the plate. Each case is
    (kind, bin, prediction, state, previous plan)."""
    from ballcatch.config import ScenarioConfig
    from ballcatch.evaluation.envelope import envelope_throws
    from ballcatch.evaluation.oracle import start_time, true_flight
    from ballcatch.planning.plan import ContactKind, RobotState
    from ballcatch.planning.planner import CatchPlanner
    from ballcatch.robot import DynamicsModel

    cfg = ScenarioConfig()
    planner = CatchPlanner.from_config(cfg, robot, table, DynamicsModel(robot))
    rng = np.random.default_rng(seed)
    cases: dict[str, list] = {"first plan at t_b": [], "re-plan in flight": [],
                              "catch re-planned after the rebound": []}  # fmt: skip
    for b, _, throw in envelope_throws(n, seed):
        flight = true_flight(cfg, throw)
        t0 = start_time(cfg, flight) + cfg.planning.budget
        p, v, _ = flight.state(t0)
        first = flight.restarted(t0, p, v, horizon=2.0)
        state = RobotState(t0, robot.ready, np.zeros(6))
        cases["first plan at t_b"].append((b, first, state, None))
        plan = planner.plan(first, state)
        if not plan.catches:
            continue
        t1 = t0 + 0.1
        if plan.first.t - t1 > 0.06:
            q, qd, qdd = plan.joints.evaluate(t1)
            p, v, _ = flight.state(t1)
            noisy = flight.restarted(t1, p + rng.normal(0, 0.01, 3), v + rng.normal(0, 0.02, 3),
                                     horizon=2.0)  # fmt: skip
            cases["re-plan in flight"].append((b, noisy, RobotState(t1, q, qd, qdd), plan))
        rebound = plan.first
        settle, cutoff = cfg.catching.rebound_settle, cfg.catching.replan_cutoff
        if rebound.kind is ContactKind.REBOUND and rebound.t_out + settle < plan.t_c - cutoff:
            t2 = rebound.t_out + settle
            q, qd, qdd = plan.joints.evaluate(t2)
            after = first.restarted(rebound.t_out, rebound.p_out, rebound.v_out)
            p, v, _ = after.state(t2)
            noisy = first.restarted(t2, p + rng.normal(0, 0.01, 3), v + rng.normal(0, 0.05, 3))
            cases["catch re-planned after the rebound"].append(
                (b, noisy, RobotState(t2, q, qd, qdd), plan)
            )
    return cases


def plan_latency(robot, table, n: int) -> dict:
    """Latency (one core) and outcome of the closed loop's planning calls (`planning_cases`)
    with the default planner, and of the first plan with the paper's planner."""
    from collections import Counter

    from ballcatch.config import ScenarioConfig
    from ballcatch.planning.planner import CatchPlanner
    from ballcatch.robot import DynamicsModel

    cfg = ScenarioConfig()
    planners = {
        "default": CatchPlanner.from_config(cfg, robot, table, DynamicsModel(robot)),
        "paper": CatchPlanner.from_config(
            replace(cfg, planning=replace(cfg.planning, strategy_set="paper")),
            robot,
            table,
            DynamicsModel(robot),
        ),
    }
    cases = planning_cases(robot, table, n)
    budgets = {name: p.settings.budget * 1e3 for name, p in planners.items()}  # each its own
    results: dict = {"budget_ms": budgets, "cases": {}}
    every = []
    for kind, calls in cases.items():
        for name, planner in planners.items():
            if name == "paper" and kind != "first plan at t_b":
                continue
            latencies, outcomes = [], Counter()
            for _, prediction, state, previous in calls:
                start = time.perf_counter()
                if kind == "catch re-planned after the rebound":
                    plan = planner.refine_catch(prediction, state, previous)
                    outcome = "none" if plan is None else plan.strategy
                else:
                    plan = planner.plan(prediction, state, previous=previous)
                    outcome = plan.strategy
                latencies.append((time.perf_counter() - start) * 1e3)
                outcomes[outcome] += 1
            if name == "default":
                every.extend(latencies)
            a = np.array(latencies)
            results["cases"][f"{name}: {kind}"] = {
                "n": len(a),
                "median_ms": float(np.median(a)),
                "p95_ms": float(np.percentile(a, 95)),
                "max_ms": float(a.max()),
                "over_budget": int(np.sum(a > budgets[name])),
                "outcomes": dict(outcomes),
            }
    a = np.array(every)
    results["default, every call"] = {
        "n": len(a), "median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)),
        "max_ms": float(a.max()), "over_budget": int(np.sum(a > budgets["default"])),
    }  # fmt: skip
    paper = results["cases"]["paper: first plan at t_b"]["median_ms"]
    default = results["cases"]["default: first plan at t_b"]["median_ms"]
    results["paper_over_default_first_plan_median"] = paper / default
    return results


def score_one_throw(robot, table, model) -> dict:
    """Scoring every candidate point of one paper-like throw (every 5 ms of its prediction
    inside the table's region, eq. 6 poses) from the table and exactly."""
    from ballcatch.estimation.prediction import DragPrediction
    from ballcatch.sim.throws import paper_throws

    g = np.array([0.0, 0.0, -9.81])
    throw = paper_throws(1, np.random.default_rng(3))[0]
    prediction = DragPrediction(0.0, throw.position, throw.velocity, g, 0.0215)
    p_b, v_b, _ = prediction.state(np.arange(0.1, 1.3, 0.005))
    normals = -v_b / np.linalg.norm(v_b, axis=1, keepdims=True)
    points = p_b - 0.119 * normals
    xs, ys, zs, _ = table.grid.axes()
    inside = np.all((points >= [xs[0], ys[0], zs[0]]) & (points <= [xs[-1], ys[-1], zs[-1]]), 1)
    points, normals = points[inside], normals[inside]
    start = time.perf_counter()
    table.lookup(points, normals)
    table_ms = (time.perf_counter() - start) * 1e3
    start = time.perf_counter()
    for p, n in zip(points, normals, strict=True):
        exact_score(model, p, plate_rotation(n))
    exact_ms = (time.perf_counter() - start) * 1e3
    return {"points": len(points), "table_ms": table_ms, "exact_ms": exact_ms}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 15
    robot = load_robot()
    start = time.perf_counter()
    table = load_or_build(robot, progress=False)
    first_s = time.perf_counter() - start
    path = table_path(robot, table.grid)
    load_ms = per_call_us(lambda: ManipulabilityTable.load(path), 3, repeats)[0] / 1e3
    model = ManipulabilityModel(robot, wd_max=table.wd_max)
    rng = np.random.default_rng(0)
    points = rng.uniform([0.35, -0.3, 0.6], [0.65, 0.5, 1.2], (100, 3))
    normals = np.array([tilt_normal(t) for t in rng.uniform(10, 60, 100)])
    lookup_1 = per_call_us(lambda: table.lookup(points[:1], normals[:1]), 200, repeats)[0]
    lookup_100 = per_call_us(lambda: table.lookup(points, normals), 50, repeats)[0]
    exact_1 = (
        per_call_us(
            lambda: [
                exact_score(model, p, plate_rotation(n))
                for p, n in zip(points[:10], normals[:10], strict=True)
            ],
            5,
            repeats,
        )[0]
        / 10
    )
    scoring = score_one_throw(robot, table, model)
    planning = plan_latency(robot, table, 3 if args.quick else 10)
    report = {
        "plans": planning,
        "candidate_scoring": scoring,
        "table_poses": int(table.score.size),
        "first_load_or_build_s": first_s,
        "load_ms": load_ms,
        "lookup_1_us": lookup_1,
        "lookup_100_us": lookup_100,
        "exact_per_point_us": exact_1,
        "exact_100_over_lookup_100": exact_1 * 100 / lookup_100,
    }
    print("Selection criteria w_j + w_d: tables against exact evaluation (median)")
    print(f"  table: {report['table_poses']} poses; first load_or_build {first_s:.2f} s")
    print(f"  load the cached table             {load_ms:10.2f} ms")
    print(f"  look up 1 candidate               {lookup_1:10.1f} us")
    print(f"  look up 100 candidates            {lookup_100:10.1f} us")
    print(f"  exact, per candidate              {exact_1:10.1f} us")
    print(f"  100 candidates: exact / table     {report['exact_100_over_lookup_100']:10.1f} x")
    print(
        f"  all {scoring['points']} candidate points of one throw: table "
        f"{scoring['table_ms']:.2f} ms, exact {scoring['exact_ms']:.1f} ms "
        f"({scoring['exact_ms'] / scoring['table_ms']:.0f}x)"
    )
    budgets = ", ".join(f"{k} {v:.0f} ms" for k, v in planning["budget_ms"].items())
    print(f"Planning calls of the closed loop (one core; budgets: {budgets})")
    for name, f in planning["cases"].items():
        print(
            f"  {name:45} {f['n']:4d} calls: median {f['median_ms']:6.1f} ms, p95 "
            f"{f['p95_ms']:6.1f} ms, max {f['max_ms']:6.1f} ms, over budget {f['over_budget']}; "
            f"{f['outcomes']}"
        )
    f = planning["default, every call"]
    print(
        f"  default planner, every call: {f['n']} calls, median {f['median_ms']:.1f} ms, p95 "
        f"{f['p95_ms']:.1f} ms (target 10), max {f['max_ms']:.1f} ms (target 25)"
    )
    print(
        "  first plan, paper's planner over the default: "
        f"{planning['paper_over_default_first_plan_median']:.1f}x (median)"
    )
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
