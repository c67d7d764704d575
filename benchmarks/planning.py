"""Planning benchmark (so far: the selection criteria): exact evaluation against the tables.

Prints the time to load the cached look-up table, to look up w_j + w_d for 1 and for 100
candidate catch points, and to evaluate it exactly (analytic IK over all solutions, Jacobian and
inertia), and the ratio. Writes ``out/bench/planning.json``. The table is built first if the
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


def plan_latency(robot, table, n: int) -> dict[str, dict]:
    """Latency and outcome of whole plans for paper-like throws and for slow lobs."""
    from collections import Counter

    from ballcatch.estimation.prediction import DragPrediction, ParabolicPrediction
    from ballcatch.planning.catch import CatchPlanner, RobotState
    from ballcatch.robot import DynamicsModel
    from ballcatch.sim.throws import paper_throws

    planner = CatchPlanner(robot, table, DynamicsModel(robot), ball_radius=0.119)
    g = np.array([0.0, 0.0, -9.81])
    rng = np.random.default_rng(1)
    cases = {
        "paper throws": [
            DragPrediction(
                0.1, t.position + 0.1 * t.velocity + 0.05 * g, t.velocity + 0.1 * g, g, 0.0215
            )
            for t in paper_throws(n, rng)
        ],
        "slow lobs": [
            ParabolicPrediction(
                0.1,
                rng.uniform([0.5, 0.4, 0.9], [0.6, 0.6, 1.1]),
                rng.uniform([-0.1, -1.0, 1.5], [0.1, -0.6, 2.0]),
                g,
            )
            for _ in range(n)
        ],
    }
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
    planning = plan_latency(robot, table, 10 if args.quick else 30)
    report = {
        "plans": planning,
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
    print("Whole plans (candidates, direct then indirect, feasibility), from the ready pose")
    for name, figures in planning.items():
        print(
            f"  {name:12} {figures['n']} throws: median {figures['median_ms']:.1f} ms, worst "
            f"{figures['worst_ms']:.1f} ms; outcomes {figures['outcomes']}"
        )
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
