"""Robust default catches (issue 25): the planner's range margin and the perturbed default throws.

1. First plans at t_b on true flights (the envelope's throws, ``--per-bin`` per 0.5 m/s bin
   from 2.5 to 6.5 m/s, 100 `paper` and 100 `close` throws) for each range margin
   (``[planning] range_margin``, degrees here): how many are planned, and how many plans come
   within 2 and 5 degrees of a joint's range end from the catch on.
2. The demo's three throws, each moved by up to 1 mm and 1 cm/s, seeds 0 .. ``--seeds``-1,
   synthetic perception, in the closed loop: caught of 60 (target 60 of 60) and how many final
   plans end within 5 degrees of a joint's range end (``plans_within_5_deg``; with the default
   margin of 5 degrees the target is 0), with the default margin and, as the baseline in the
   same run, with none (``--skip-loop``: leave this out; about 3 min per margin on 2 cores).
3. With ``--near-loop``: the closed loop (projected perception) for each margin on the envelope
   throws whose first plan without a margin comes within 8 degrees of a range end (88 of the
   240 of ``--per-bin 30``; about 3 min per margin on 2 cores).

Writes ``out/bench/range_margin.json``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from common import write_report

from ballcatch.config import replace

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "range_margin.json"


def with_margin(cfg, degrees: float):
    return replace(cfg, planning=replace(cfg.planning, range_margin=math.radians(degrees)))


def first_plans(margins: list[float], per_bin: int) -> dict:
    from ballcatch.config import ScenarioConfig
    from ballcatch.evaluation.envelope import envelope_throws
    from ballcatch.evaluation.oracle import start_time, true_flight
    from ballcatch.planning.lut import GridSpec, load_or_build
    from ballcatch.planning.plan import RobotState
    from ballcatch.planning.planner import CatchPlanner
    from ballcatch.robot import DynamicsModel, load_robot
    from ballcatch.sim.distributions import CLOSE, PAPER

    base = ScenarioConfig()
    robot = load_robot(base.robot.name)
    table = load_or_build(robot, GridSpec.from_config(base))
    sets = {
        "envelope": [t for _, _, t in envelope_throws(per_bin, 0)],
        "paper": PAPER.sample(100, 1),
        "close": CLOSE.sample(100, 11),
    }
    report = {}
    for degrees in margins:
        cfg = with_margin(base, degrees)
        planner = CatchPlanner.from_config(cfg, robot, table, DynamicsModel(robot))
        row = {}
        for name, throws in sets.items():
            planned, clearances = 0, []
            for throw in throws:
                flight = true_flight(cfg, throw)
                t0 = start_time(cfg, flight) + cfg.planning.budget
                p, v, _ = flight.state(t0)
                plan = planner.plan(
                    flight.restarted(t0, p, v, horizon=2.0),
                    RobotState(t0, robot.ready, np.zeros(6)),
                )
                if plan.catches:
                    planned += 1
                    clearances.append(math.degrees(plan.range_clearance(robot.joint_limits)))
            c = np.array(clearances)
            row[name] = {
                "throws": len(throws),
                "planned": planned,
                "within_2_deg": int(np.sum(c < 2.0)),
                "within_5_deg": int(np.sum(c < 5.0)),
                "closest_deg": round(float(c.min()), 2) if len(c) else None,
            }
        report[f"{degrees:g} deg"] = row
        print(
            f"margin {degrees:4.1f} deg: "
            + "  ".join(
                f"{name} {r['planned']}/{r['throws']} planned "
                f"({r['within_5_deg']} within 5 deg, closest {r['closest_deg']})"
                for name, r in row.items()
            ),
            flush=True,
        )
    return report


def near_loop(margins: list[float], per_bin: int, workers: int) -> dict:
    from ballcatch.config import ScenarioConfig, config_to_dict
    from ballcatch.evaluation.backends import run_parallel
    from ballcatch.evaluation.campaign import Job, run_job
    from ballcatch.evaluation.envelope import envelope_throws
    from ballcatch.evaluation.oracle import start_time, true_flight
    from ballcatch.planning.lut import GridSpec, load_or_build
    from ballcatch.planning.plan import RobotState
    from ballcatch.planning.planner import CatchPlanner
    from ballcatch.robot import DynamicsModel, load_robot

    base = with_margin(ScenarioConfig(), 0.0)
    robot = load_robot(base.robot.name)
    table = load_or_build(robot, GridSpec.from_config(base))
    planner = CatchPlanner.from_config(base, robot, table, DynamicsModel(robot))
    near = []
    for b, i, throw in envelope_throws(per_bin, 0):
        flight = true_flight(base, throw)
        t0 = start_time(base, flight) + base.planning.budget
        p, v, _ = flight.state(t0)
        plan = planner.plan(
            flight.restarted(t0, p, v, horizon=2.0), RobotState(t0, robot.ready, np.zeros(6))
        )
        if plan.catches and plan.range_clearance(robot.joint_limits) < math.radians(8.0):
            near.append((1000 * b + i, throw))
    report = {"throws": len(near)}
    for degrees in margins:
        config = config_to_dict(with_margin(ScenarioConfig(), degrees))
        jobs = [Job(k, t.to_dict(), config, k, "projected") for k, t in near]
        outcomes = [r["result"]["outcome"] for r in run_parallel(run_job, jobs, workers)]
        counts = {o: outcomes.count(o) for o in sorted(set(outcomes))}
        report[f"{degrees:g} deg"] = counts
        print(f"near a range end ({len(near)} throws), margin {degrees:g} deg: {counts}",
              flush=True)  # fmt: skip
    return report


def perturbed_loop(margins: list[float], seeds: int, workers: int) -> dict:
    from ballcatch.config import ScenarioConfig
    from ballcatch.evaluation.perturbed import perturbed_defaults, run_perturbed_defaults

    throws = perturbed_defaults(seeds)
    report = {}
    for degrees in margins:
        cfg = with_margin(ScenarioConfig(), degrees)
        start = time.perf_counter()
        records = list(run_perturbed_defaults(cfg, throws, "synthetic", workers))
        results = [r.get("result") for _, r in records]
        caught = {name: 0 for name in dict.fromkeys(t.name for t in throws)}
        for t, r in zip(throws, results, strict=True):
            caught[t.name] += r is not None and r["outcome"] == "caught"
        margin = math.radians(degrees)
        within = sum(
            1
            for r in results
            if r is not None
            and r.get("range_clearance") is not None
            and r["range_clearance"] < max(margin, math.radians(5.0)) - 1e-9
        )
        report[f"{degrees:g} deg"] = {
            "episodes": len(throws),
            "caught": sum(caught.values()),
            "caught_per_throw": caught,
            "errors": sum(r is None for r in results),
            "plans_within_5_deg": within,
            "wall_s": round(time.perf_counter() - start, 1),
        }
        print(
            f"perturbed default throws, margin {degrees:g} deg: caught "
            f"{sum(caught.values())} of {len(throws)} {caught}, plans ending within 5 deg of a "
            f"range end: {within}",
            flush=True,
        )
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--margins", type=float, nargs="+", default=[0, 2, 5, 8, 12])
    parser.add_argument("--per-bin", type=int, default=30)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--skip-loop", action="store_true")
    parser.add_argument("--near-loop", action="store_true")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    from ballcatch.config import ScenarioConfig

    default = math.degrees(ScenarioConfig().planning.range_margin)
    report = {
        "default_margin_deg": round(default, 3),
        "first_plans": first_plans(args.margins, args.per_bin),
    }
    if not args.skip_loop:
        loop = perturbed_loop([default, 0.0], args.seeds, args.workers)
        report["perturbed_default_throws"] = loop
    if args.near_loop:
        report["near_range_end_closed_loop"] = near_loop(args.margins, args.per_bin, args.workers)
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
