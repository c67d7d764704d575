"""Campaign benchmark: throughput of the local process pool with 1 and with all workers and of
the Ray backend, and peak memory of a campaign worker and of the look-up table.

Every run plays the same throws (the ``close`` distribution: a mix of direct and indirect
catches) in a fresh directory, so the runs do equal work; the ratios are against the one-worker
local run of the same invocation. Writes ``out/bench/campaign.json``.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import write_report

os.environ.setdefault("MUJOCO_GL", "egl")
DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "campaign.json"

_WORKER_MEMORY = """
import os, resource
os.environ.setdefault("MUJOCO_GL", "egl")
from ballcatch.config import ScenarioConfig
from ballcatch.evaluation.campaign import Job, run_job
from ballcatch.config import config_to_dict
from ballcatch.sim.throws import DEFAULT_THROWS
throw = DEFAULT_THROWS["toss"].to_dict()
record = run_job(Job(0, throw, config_to_dict(ScenarioConfig()), 0, None))
assert "result" in record, record
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    from ballcatch.evaluation.campaign import run_campaign
    from ballcatch.evaluation.runner import RunOptions
    from ballcatch.planning.lut import load_or_build
    from ballcatch.robot import load_robot
    from ballcatch.sim.distributions import CLOSE

    table = load_or_build(load_robot(), progress=False)
    cores = os.cpu_count() or 1
    throws = CLOSE.sample(4 if args.quick else 12, seed=0)
    runs = {}
    for name, kwargs in {
        "local, 1 worker": {"workers": 1},
        f"local, {cores} workers": {"workers": cores},
        f"ray, {cores} workers": {"workers": cores, "backend": "ray"},
    }.items():
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            options = RunOptions(seed=0, progress=False, **kwargs)
            summary = run_campaign(Path(tmp), None, options, throws=throws, report=False)
            wall = time.perf_counter() - start
        runs[name] = {
            "throws": len(throws),
            "wall_s": wall,
            "throws_per_minute": 60 * len(throws) / wall,
            "caught": summary["caught"],
        }
    base = runs["local, 1 worker"]["wall_s"]
    for figures in runs.values():
        figures["speedup_vs_1_worker"] = base / figures["wall_s"]
    worker_kb = int(
        subprocess.run(
            [sys.executable, "-c", _WORKER_MEMORY], capture_output=True, text=True, check=True
        ).stdout.split()[-1]
    )
    table_mb = sum(a.nbytes for a in (table.score, table.wj, table.wd)) / 2**20
    report = {
        "runs": runs,
        "worker_peak_rss_mb": worker_kb / 1024,
        "table_arrays_mb": table_mb,
        "this_process_peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    print(f"Campaign throughput ({len(throws)} throws of the close distribution, 3-6 s episodes)")
    for name, f in runs.items():
        print(
            f"  {name:18} {f['wall_s']:7.1f} s  {f['throws_per_minute']:6.1f} throws/min  "
            f"{f['speedup_vs_1_worker']:.2f}x of 1 worker  ({f['caught']} caught)"
        )
    print(
        f"  peak memory of a campaign worker (one episode): {report['worker_peak_rss_mb']:.0f} MB"
    )
    print(f"  look-up table arrays: {table_mb:.1f} MB")
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
