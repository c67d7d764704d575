"""Envelope benchmark: the catch envelope with a few throws per bin (`ballcatch experiment
envelope`), on all cores.

Per 0.5 m/s bin of arrival speed (2.5-6.5 m/s): the oracle's catchable share, the catch rates
of the paper's planner and of the default planner in the closed loop with ``synthetic``
images, and how many of the catchable throws the default planner planned. Writes
``out/bench/envelope.json`` (the summary) and the run under ``out/bench/envelope/``; the
figure of docs/reproduction.md comes from a larger run of the same command.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from pathlib import Path

from common import write_report

os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "out" / "bench" / "envelope.json"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--n-per-bin", type=int)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    from ballcatch.evaluation.envelope import run_envelope
    from ballcatch.evaluation.runner import RunOptions

    n = args.n_per_bin or (1 if args.quick else 4)
    run_dir = args.out.parent / "envelope"
    shutil.rmtree(run_dir, ignore_errors=True)  # a fresh measurement, not a resumed one
    start = time.perf_counter()
    options = RunOptions(perception="synthetic", workers=args.workers, progress=False)
    summary = run_envelope(run_dir, None, options, n_per_bin=n)
    wall = time.perf_counter() - start
    print(f"Catch envelope: {n} throws per bin, synthetic images, {args.workers} workers, "
          f"{wall:.0f} s")  # fmt: skip
    print("  speed [m/s]  catchable  default (planned of catchable)  paper")
    report = {"n_per_bin": n, "wall_s": wall, "bins": {}}
    for b in summary["bins"]:
        o, d, p = b["oracle"], b["default"], b["paper"]
        key = f"{b['speed_low']:.1f}-{b['speed_high']:.1f}"
        report["bins"][key] = {
            "catchable": o["catchable"], "n": o["n"], "default_caught": d["caught"],
            "default_planned_of_catchable": d["planned_of_catchable"],
            "paper_caught": p["caught"],
        }  # fmt: skip
        print(f"  {key:11}  {o['catchable']:3d}/{o['n']:<3d}   {d['caught']:3d}/{d['n']:<3d} "
              f"({d['planned_of_catchable']} of {o['catchable']})            "
              f"{p['caught']:3d}/{p['n']}")  # fmt: skip
    latency = summary["default_plan_latency_ms"]
    if latency:
        report["default_plan_latency_ms"] = {k: latency[k] for k in ("median", "p95", "max")}
        print(f"  default planner latency in the loop: median {latency['median']:.1f} ms, "
              f"p95 {latency['p95']:.1f} ms, max {latency['max']:.1f} ms")  # fmt: skip
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
