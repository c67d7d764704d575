"""Oracle benchmark: is the catchability oracle honest, and what does its search cost?

For throws of the paper's distribution and of the envelope's speed bins (2.5-6.5 m/s): the
oracle's verdict (`ballcatch.evaluation.oracle.judge_throw`) and, for each catchable throw, its
plan replayed in the plant with exact ball measurements. Prints the catchable share, the share
of replays caught (target: >= 95 % of the catchable), the binding limits of the others and the
search's wall time per throw (one core). Writes ``out/bench/oracle.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from common import write_report

os.environ.setdefault("MUJOCO_GL", "egl")

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "oracle.json"


def _judge(job: tuple) -> dict:
    from ballcatch.config import ScenarioConfig
    from ballcatch.evaluation.campaign import episode_seed
    from ballcatch.evaluation.oracle import judge_throw
    from ballcatch.planning.lut import load_or_build
    from ballcatch.robot import load_robot
    from ballcatch.sim.throws import throw_from_dict

    group, index, throw = job
    robot = load_robot()
    table = load_or_build(robot, progress=False)
    start = time.perf_counter()
    verdict, replay = judge_throw(
        ScenarioConfig(), throw_from_dict(throw), robot, table, replay=True,
        seed=episode_seed(0, index),
    )  # fmt: skip
    return {
        "group": group,
        "catchable": verdict.catchable,
        "strategy": verdict.strategy,
        "reason": verdict.reason,
        "search_s": verdict.seconds,
        "total_s": time.perf_counter() - start,
        "replay": None if replay is None else replay["outcome"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    from ballcatch.evaluation.envelope import envelope_throws
    from ballcatch.planning.lut import load_or_build
    from ballcatch.robot import load_robot
    from ballcatch.sim.distributions import PAPER

    load_or_build(load_robot(), progress=False)
    n_paper, n_bin = (8, 2) if args.quick else (40, 5)
    jobs = [("paper", i, t.to_dict()) for i, t in enumerate(PAPER.sample(n_paper, 11))]
    jobs += [
        (f"{2.5 + 0.5 * b:.1f}-{3.0 + 0.5 * b:.1f} m/s", 1000 + 100 * b + i, t.to_dict())
        for b, i, t in envelope_throws(n_bin, 11)
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(_judge, jobs))
    report: dict = {"workers": args.workers, "groups": {}}
    print(f"Catchability oracle: {len(rows)} throws, each catchable plan replayed in the plant")
    for group in dict.fromkeys(r["group"] for r in rows):
        mine = [r for r in rows if r["group"] == group]
        catchable = [r for r in mine if r["catchable"]]
        caught = sum(r["replay"] == "caught" for r in catchable)
        report["groups"][group] = {
            "n": len(mine),
            "catchable": len(catchable),
            "replays_caught": caught,
            "reasons": dict(Counter(r["reason"] for r in mine if not r["catchable"])),
        }
        print(f"  {group:14} {len(catchable):3d} of {len(mine):3d} catchable, replays caught "
              f"{caught} of {len(catchable)}")  # fmt: skip
    catchable = [r for r in rows if r["catchable"]]
    caught = sum(r["replay"] == "caught" for r in catchable)
    search = np.array([r["search_s"] for r in rows])
    report.update(
        catchable=len(catchable),
        n=len(rows),
        replays_caught=caught,
        replay_caught_share=caught / len(catchable) if catchable else None,
        replay_outcomes=dict(Counter(r["replay"] for r in catchable)),
        search_s_median=float(np.median(search)),
        search_s_max=float(search.max()),
    )
    print(f"  all: {len(catchable)} of {len(rows)} catchable; replays caught {caught} of "
          f"{len(catchable)} ({report['replay_caught_share']:.1%}; target >= 95 %); "
          f"{report['replay_outcomes']}")  # fmt: skip
    print(f"  search per throw (one core): median {report['search_s_median']:.2f} s, "
          f"max {report['search_s_max']:.2f} s")  # fmt: skip
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
