"""Catching benchmark: outcomes of whole closed-loop episodes and their cost.

Runs the default direct and indirect throws with several seeds (``projected`` perception, and a
few with ``synthetic`` images) and paper-like throws from where the paper's thrower stood
(`ballcatch.sim.throws.paper_throws`), on a process pool; prints the outcome counts per group
and the wall time per episode (and its real-time factor: simulated over wall time; an episode
runs 3 s, longer while the ball has not settled on the plate). Writes
``out/bench/catching.json``. This is a small first measurement; the evaluation campaigns
(Wilson intervals, failure reasons, thousands of throws) are the next issue's.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections import Counter, defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from common import write_report

os.environ.setdefault("MUJOCO_GL", "egl")

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "catching.json"


def _episode(job: tuple) -> tuple:
    """One episode through the campaign's worker function (table loaded once per worker)."""
    from ballcatch.config import ScenarioConfig, config_to_dict
    from ballcatch.evaluation.campaign import Job, run_job
    from ballcatch.sim.throws import DEFAULT_THROWS, Throw

    group, name, seed, position, velocity, perception = job
    throw = DEFAULT_THROWS.get(name) or Throw(np.array(position), np.array(velocity))
    start = time.perf_counter()
    record = run_job(Job(0, throw.to_dict(), config_to_dict(ScenarioConfig()), seed, perception))
    wall = time.perf_counter() - start
    if "error" in record:
        raise RuntimeError(record["error"])
    r = record["result"]
    return group, f"{r['outcome']} ({r['strategy']})", wall, r["details"]["duration_s"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    from ballcatch.planning.lut import load_or_build
    from ballcatch.robot import load_robot
    from ballcatch.sim.throws import paper_throws

    load_or_build(load_robot(), progress=False)  # built once before the workers need it
    seeds, synthetic, paper = (3, 1, 4) if args.quick else (10, 3, 20)
    jobs = [
        (f"{n}, projected", n, s, None, None, "projected")
        for n in ("lob", "toss", "throw")
        for s in range(seeds)
    ]
    jobs += [
        (f"{n}, synthetic", n, s, None, None, "synthetic")
        for n in ("lob", "toss", "throw")
        for s in range(synthetic)
    ]
    for i, t in enumerate(paper_throws(paper, np.random.default_rng(7))):
        jobs.append(
            ("paper-like, projected", "", i, t.position.tolist(), t.velocity.tolist(), "projected")
        )
    outcomes: dict[str, Counter] = defaultdict(Counter)
    walls: dict[str, list[float]] = defaultdict(list)
    factors: dict[str, list[float]] = defaultdict(list)
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        for group, outcome, wall, simulated in pool.map(_episode, jobs):
            outcomes[group][outcome] += 1
            walls[group].append(wall)
            factors[group].append(simulated / wall)
    total = time.perf_counter() - start
    report = {"workers": args.workers, "episodes": len(jobs), "total_s": total, "groups": {}}
    print(f"Closed-loop episodes (3-6 s simulated each), {args.workers} workers")
    for group in outcomes:
        median = statistics.median(walls[group])
        factor = statistics.median(factors[group])
        report["groups"][group] = {
            "n": len(walls[group]),
            "outcomes": dict(outcomes[group]),
            "wall_s_median": median,
            "real_time_factor": factor,
        }
        print(f"  {group:20} n={len(walls[group]):3}  {dict(outcomes[group])}")
        print(f"  {'':20} wall {median:.2f} s per episode (median), {factor:.2f}x real time")
    print(f"  all {len(jobs)} episodes in {total:.1f} s")
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
