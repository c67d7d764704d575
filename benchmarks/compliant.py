"""Compliant-mount benchmark: what the mount absorbs, and what it catches at 4.5-5.5 m/s.

Issue 14's targets, measured in one run against the rigid plate as the baseline:

* the effective restitution of a 1 m/s mismatch (`ballcatch.sim.impact_trial`; target < 0.2),
  the plate held and the plate moving down at 2 m/s, for ``configs/compliant.toml`` and the
  rigid plate;
* the closed-loop catch rate on the same throws arriving at 4.5-5.5 m/s
  (`ballcatch.evaluation.envelope.bin_distribution`, projected perception, the same episode seeds),
  for the paper's planner and the default one, rigid and compliant, with the ratio compliant /
  rigid (target >= 2).

The `paper` distribution's overall rate (target >= 70 %) takes a campaign
(``ballcatch campaign --config configs/compliant.toml --n 200 --distribution paper --seed 1``,
about 15 min on 2 cores): docs/reproduction.md. Writes ``out/bench/compliant.json``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from common import write_report

from ballcatch.config import replace

os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "out" / "bench" / "compliant.json"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="4 throws instead of 16")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    from ballcatch.config import config_to_dict, load_config
    from ballcatch.evaluation.backends import run_parallel
    from ballcatch.evaluation.campaign import Job, episode_seed, run_job
    from ballcatch.evaluation.envelope import bin_distribution
    from ballcatch.evaluation.summary import wilson_interval
    from ballcatch.sim.impact_trial import impact_trial

    compliant = load_config(ROOT / "configs" / "compliant.toml")
    rigid = replace(compliant, robot=replace(compliant.robot, end_effector="rigid"))
    report: dict = {"impact": {}, "closed_loop": {}}
    for label, cfg in (("rigid", rigid), ("compliant", compliant)):
        held, moving = impact_trial(cfg, 1.0), impact_trial(cfg, 3.0, 2.0)
        report["impact"][label] = {"held": held.as_dict(), "moving": moving.as_dict()}
        print(
            f"{label:9} 1 m/s mismatch: effective restitution {held.restitution:.3f} (held), "
            f"{moving.restitution:.3f} (plate moving at 2 m/s); peak force {held.peak_force:.0f} N"
        )
    n = 4 if args.quick else 16
    throws = bin_distribution(4.5, 5.5).sample(n, seed=14)
    jobs, keys = [], []
    for planner in ("paper", "default"):
        for label, base in (("rigid", rigid), ("compliant", compliant)):
            cfg = replace(base, planning=replace(base.planning, strategy_set=planner))
            config = config_to_dict(cfg)
            for i, throw in enumerate(throws):
                keys.append((planner, label, i))
                jobs.append(
                    Job(len(jobs), throw.to_dict(), config, episode_seed(14, i), "projected")
                )
    outcomes = {}
    for record in run_parallel(run_job, jobs, os.cpu_count() or 1):
        outcomes[keys[record["index"]]] = record.get("result", {}).get("outcome", "error")
    for planner in ("paper", "default"):
        rates = {}
        for label in ("rigid", "compliant"):
            caught = sum(outcomes[(planner, label, i)] == "caught" for i in range(n))
            rates[label] = caught / n
            report["closed_loop"][f"{planner}/{label}"] = {
                "caught": caught,
                "n": n,
                "ci95": wilson_interval(caught, n),
            }
        ratio = rates["compliant"] / rates["rigid"] if rates["rigid"] else None
        report["closed_loop"][f"{planner}/ratio"] = ratio
        shown = "n/a, the rigid plate caught none" if ratio is None else f"{ratio:.2f}"
        print(
            f"{planner:7} planner, {n} throws at 4.5-5.5 m/s: rigid {100 * rates['rigid']:.0f} %, "
            f"compliant {100 * rates['compliant']:.0f} %, ratio {shown} (target >= 2)"
        )
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
