"""Estimation benchmark: cost of one estimator update and of one prediction query.

For each estimator (the paper's RLS, the drag-aware EKF): the median time of one `update`
(a measurement at 150 Hz, after the estimator is initialised), of building the prediction, and
of the planner's typical queries on it (position at one time; position at 500 times; the time the
ball reaches a plane). Writes ``out/bench/estimation.json``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from common import per_call_us, write_report

from ballcatch.config import ScenarioConfig
from ballcatch.estimation.pipeline import ESTIMATORS, make_estimator
from ballcatch.perception.measurement import BallMeasurement

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "estimation.json"
G = np.array([0.0, 0.0, -9.81])


def flight(n: int, rng: np.random.Generator) -> list[BallMeasurement]:
    t = np.arange(n) / 150.0
    p = np.array([0.5, 2.5, 1.4]) + np.outer(t, [0.0, -4.0, 2.8]) + 0.5 * np.outer(t**2, G)
    p += rng.normal(0, 0.003, p.shape)
    return [BallMeasurement(i, t[i], t[i] + 0.01, p[i], 1.0) for i in range(n)]


def bench_estimator(name: str, repeats: int) -> dict[str, float]:
    cfg = ScenarioConfig()
    rng = np.random.default_rng(0)
    stream = flight(160, rng)
    results: dict[str, float] = {}

    # updates: a fresh estimator per repeat, fed 10 samples to initialise, then timed
    samples = []
    for _ in range(repeats):
        estimator = make_estimator(name, cfg, 0.0)
        for m in stream[:10]:
            estimator.update(m)
        start = time.perf_counter()
        for m in stream[10:]:
            estimator.update(m)
        samples.append((time.perf_counter() - start) / (len(stream) - 10) * 1e6)
    results["update_us"], results["update_best_us"] = statistics.median(samples), min(samples)

    estimator = make_estimator(name, cfg, 0.0)
    for m in stream[:16]:
        estimator.update(m)
    results["prediction_us"] = per_call_us(estimator.prediction, 200, repeats)[0]
    prediction = estimator.prediction()
    prediction.position(0.5)  # the drag prediction integrates on first use
    results["first_query_us"] = per_call_us(
        lambda: estimator.prediction().position(0.5), 50, repeats
    )[0]
    results["position_1_us"] = per_call_us(lambda: prediction.position(0.6), 2000, repeats)[0]
    many = np.linspace(0.2, 1.0, 500)
    results["position_500_us"] = per_call_us(lambda: prediction.position(many), 200, repeats)[0]
    results["time_at_plane_us"] = per_call_us(
        lambda: prediction.time_at_plane([0.5, 0.0, 0.0], [0.0, 1.0, 0.0], horizon=1.0),
        50,
        repeats,
    )[0]
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 15
    report = {name: bench_estimator(name, repeats) for name in ESTIMATORS}
    print("Estimators (median us per call; update_best: best repeat)")
    keys = list(next(iter(report.values())))
    print(f"  {'':10}" + "".join(f"{k.removesuffix('_us'):>16}" for k in keys))
    for name, figures in report.items():
        print(f"  {name:10}" + "".join(f"{figures[k]:16.2f}" for k in keys))
    ratio = report["drag_ekf"]["update_us"] / report["rls"]["update_us"]
    print(f"  drag_ekf / rls update cost: {ratio:.1f}x")
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
