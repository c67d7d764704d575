"""Planning benchmark (so far: the selection criteria): exact evaluation against the tables.

Prints the time to load the cached look-up table, to look up w_j + w_d for 1 and for 100
candidate catch points, and to evaluate it exactly (analytic IK over all solutions, Jacobian and
inertia), and the ratio. Writes ``out/bench/planning.json``. The table is built first if the
cache has none (about 20 s on 2 cores; that build time is printed too).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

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


def median_us(fn, calls: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        times.append((time.perf_counter() - start) / calls * 1e6)
    return statistics.median(times)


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
    load_ms = median_us(lambda: ManipulabilityTable.load(path), 3, repeats) / 1e3
    model = ManipulabilityModel(robot, wd_max=table.wd_max)
    rng = np.random.default_rng(0)
    points = rng.uniform([0.35, -0.3, 0.6], [0.65, 0.5, 1.2], (100, 3))
    normals = np.array([tilt_normal(t) for t in rng.uniform(10, 60, 100)])
    lookup_1 = median_us(lambda: table.lookup(points[:1], normals[:1]), 200, repeats)
    lookup_100 = median_us(lambda: table.lookup(points, normals), 50, repeats)
    exact_1 = (
        median_us(
            lambda: [
                exact_score(model, p, plate_rotation(n))
                for p, n in zip(points[:10], normals[:10], strict=True)
            ],
            5,
            repeats,
        )
        / 10
    )
    report = {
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
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
