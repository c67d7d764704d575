"""Balancing benchmark: a ball placed 8 cm off the centre of a held plate, back within 1 cm.

The issue-13 target (<= 1.5 s) for the default loop (LQR on the ball-on-plate model, fused F/T
and camera estimate) against the earlier PD law with the low-pass F/T estimate, measured in the
same run, in four directions (`ballcatch.sim.balance_trial`). Prints the times and their ratio;
writes ``out/bench/balancing.json``.
"""

from __future__ import annotations

import argparse
import os
import statistics
from pathlib import Path

from common import write_report

os.environ.setdefault("MUJOCO_GL", "egl")

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "balancing.json"
LAWS = {"lqr": {}, "pd": {"balancing": "pd", "plate_estimator": "lowpass"}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    from ballcatch.planning.lut import load_or_build
    from ballcatch.robot import load_robot
    from ballcatch.sim.balance_trial import back_within, ball_on_held_plate, run_trial

    table = load_or_build(load_robot(), progress=False)
    offsets = (
        [(0.08, 0.0)] if args.quick else [(0.08, 0.0), (0.0, 0.08), (-0.08, 0.0), (0.0, -0.08)]
    )
    report = {}
    for name, catching in LAWS.items():
        times, ends = [], []
        for offset in offsets:
            world, catcher = ball_on_held_plate(offset, table, **catching)
            log = run_trial(world, catcher, 2.5)
            times.append(back_within(log))
            ends.append(float(log.speed[log.t > 2.0].max()))
        report[name] = {"back_within_1cm_s": times, "end_speed_max_m_s": ends}
        listed = ", ".join(f"{t:.2f}" for t in times)
        print(
            f"{name:4} 8 cm off -> within 1 cm after {listed} s; largest relative speed over "
            f"the last 0.5 s {max(ends) * 100:.2f} cm/s"
        )
    ratio = statistics.median(report["lqr"]["back_within_1cm_s"]) / statistics.median(
        report["pd"]["back_within_1cm_s"]
    )
    report["ratio_lqr_over_pd"] = ratio
    print(f"LQR / PD time: {ratio:.2f} (target: LQR <= 1.5 s)")
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
