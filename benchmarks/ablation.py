"""Ablation benchmark: what each piece of the default planner adds, against the oracle.

On the envelope's throws (2.5-6.5 m/s) with their true flights, the first plan at t_b from the
ready pose (one core) with the default planner and with one piece taken away at a time: the
moving first contact (the paper's two strategies only), the exit velocities taken in turn
(least joint-speed load first instead), the forward part of the exit velocity, the free turn
about the plate normal, the joint-shaped stop, the gentle stop, the direct catch as a fallback.
(Some earn their place in the closed loop rather than here: docs/planning.md.)
Prints how many of the throws each plans (all are catchable by the oracle: docs/planning.md)
and its latency. Writes ``out/bench/ablation.json``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from common import write_report

from ballcatch.config import replace

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "ablation.json"

VARIANTS = {
    "default": {},
    "the paper's strategies only (no moving contact)": {"strategy_set": "paper"},
    "no exit velocities in turn (least load first)": {"moving": {"diverse_candidates": False}},
    "no forward exit speed (straight up)": {"moving": {"exit_forward": (0.0,)}},
    "no free turn about the normal": {"free_turn": False},
    "no joint-shaped stop": {"stop_shapes": ("cartesian",)},
    "no gentle stop (paper's 30 m/s^2)": {"min_stop_time": 0.0},
    "moving only (no direct fallback)": {"strategies": ("moving",)},
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    from ballcatch.config import ScenarioConfig
    from ballcatch.evaluation.envelope import envelope_throws
    from ballcatch.evaluation.oracle import start_time, true_flight
    from ballcatch.planning import strategy as strategy_module
    from ballcatch.planning.lut import GridSpec, load_or_build
    from ballcatch.planning.plan import RobotState
    from ballcatch.planning.planner import CatchPlanner
    from ballcatch.robot import DynamicsModel, load_robot

    robot = load_robot()
    cfg = ScenarioConfig()
    table = load_or_build(robot, GridSpec.from_config(cfg), progress=False)
    cases = []
    for b, _, throw in envelope_throws(2 if args.quick else 10, 3):
        flight = true_flight(cfg, throw)
        t0 = start_time(cfg, flight) + cfg.planning.budget
        p, v, _ = flight.state(t0)
        cases.append((b, flight.restarted(t0, p, v, horizon=2.0), t0))
    report = {"throws": len(cases), "variants": {}}
    print(f"Ablation: the first plan at t_b for {len(cases)} envelope throws (2.5-6.5 m/s)")
    for name, change in VARIANTS.items():
        settings = replace(cfg.planning, **change)
        if name.startswith("the paper"):  # the set's own settings, but ours where they differ
            settings = replace(
                strategy_module.effective_settings(settings), strategies=("direct", "indirect")
            )
        planner = CatchPlanner.from_config(cfg, robot, table, DynamicsModel(robot), settings)
        planned, latencies = np.zeros(8, dtype=int), []
        for b, prediction, t0 in cases:
            start = time.perf_counter()
            plan = planner.plan(prediction, RobotState(t0, robot.ready, np.zeros(6)))
            latencies.append((time.perf_counter() - start) * 1e3)
            planned[b] += plan.catches
        a = np.array(latencies)
        report["variants"][name] = {
            "planned": int(planned.sum()),
            "planned_per_bin": planned.tolist(),
            "median_ms": float(np.median(a)),
            "p95_ms": float(np.percentile(a, 95)),
        }
        print(f"  {name:50} {planned.sum():3d} of {len(cases)} planned {planned.tolist()}; "
              f"median {np.median(a):5.1f} ms, p95 {np.percentile(a, 95):5.1f} ms")  # fmt: skip
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
