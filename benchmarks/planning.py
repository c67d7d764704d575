"""Planning benchmark: the selection criteria from the tables against exact evaluation, and the
latency and outcome of whole catch plans.

Prints the time to load the cached look-up table, to look up w_j + w_d for 1 and for 100
candidate catch points, and to evaluate it exactly (analytic IK over all solutions, Jacobian and
inertia), and the ratio; then, for balls at 2.5-4 m/s and for paper-like throws, the planning
latency (median, worst; one core) and how many were planned direct, indirect or not at all.
Writes ``out/bench/planning.json``. The table is built first if the
cache has none (about 20 s on 2 cores; that build time is printed too).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from common import per_call_us, write_report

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


def aimed_predictions(n: int, speed: float, rng: np.random.Generator) -> list:
    """Balls that reach a point of the catch region (x 0.45-0.6, y 0-0.4, z 0.7-1.1 m) at
    ``speed`` m/s, descending at 30-60 degrees along -y, 0.5 s after the prediction starts."""
    from ballcatch.estimation.prediction import ParabolicPrediction

    g = np.array([0.0, 0.0, -9.81])
    predictions = []
    for _ in range(n):
        aim = rng.uniform([0.45, 0.0, 0.7], [0.6, 0.4, 1.1])
        angle = np.deg2rad(rng.uniform(30.0, 60.0))
        v_aim = speed * np.array([0.0, -np.cos(angle), -np.sin(angle)])
        T = 0.5
        predictions.append(
            ParabolicPrediction(0.1, aim - v_aim * T + 0.5 * g * T**2, v_aim - g * T, g)
        )
    return predictions


def plan_latency(robot, table, n: int) -> dict[str, dict]:
    """Latency and outcome of whole plans (candidates, direct then indirect, feasibility) from
    the ready pose, for balls at several speeds and for paper-like throws."""
    from collections import Counter

    from ballcatch.planning.catch import CatchPlanner, RobotState

    from ballcatch.estimation.prediction import DragPrediction
    from ballcatch.robot import DynamicsModel
    from ballcatch.sim.throws import paper_throws

    planner = CatchPlanner(robot, table, DynamicsModel(robot), ball_radius=0.119)
    g = np.array([0.0, 0.0, -9.81])
    rng = np.random.default_rng(1)
    cases = {f"{v:.1f} m/s aimed": aimed_predictions(n, v, rng) for v in (2.5, 3.0, 3.5, 4.0)}
    cases["paper throws"] = [
        DragPrediction(
            0.1, t.position + 0.1 * t.velocity + 0.05 * g, t.velocity + 0.1 * g, g, 0.0215
        )
        for t in paper_throws(n, rng)
    ]
    results = {}
    for name, predictions in cases.items():
        latencies, outcomes = [], Counter()
        for prediction in predictions:
            start = time.perf_counter()
            plan = planner.plan(prediction, RobotState(0.1, robot.ready, np.zeros(6)))
            latencies.append((time.perf_counter() - start) * 1e3)
            outcomes[plan.strategy] += 1
        results[name] = {
            "n": len(predictions),
            "median_ms": statistics.median(latencies),
            "worst_ms": max(latencies),
            "outcomes": dict(outcomes),
        }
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
    planning = plan_latency(robot, table, 10 if args.quick else 30)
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
    print("Whole plans (candidates, direct then indirect, feasibility), from the ready pose")
    for name, figures in planning.items():
        print(
            f"  {name:15} {figures['n']} throws: median {figures['median_ms']:.1f} ms, worst "
            f"{figures['worst_ms']:.1f} ms; outcomes {figures['outcomes']}"
        )
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
