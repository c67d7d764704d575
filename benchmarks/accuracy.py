"""Accuracy benchmark: joint tracking of the reference motion under model mismatch.

The reference motion (about 1 rad on every joint, quintic, 0.4 s; `ballcatch.sim.tracking`) is
tracked by computed-torque feed-forward + PD in the plant, once per seed; each seed draws another
model mismatch (default +-5 % on masses and inertias). Printed: RMS and maximum tracking error per
joint (median and worst over the seeds), and the same without the feed-forward as the baseline,
measured in the same run. Writes ``out/bench/accuracy.json``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from common import write_report

from ballcatch.config import ScenarioConfig, replace
from ballcatch.control.joint_controller import JointController
from ballcatch.robot import DynamicsModel
from ballcatch.sim.tracking import reference_motion, track
from ballcatch.sim.world import World

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "accuracy.json"


def tracking_errors(cfg: ScenarioConfig, seeds: range) -> dict[str, np.ndarray]:
    """RMS and max error (seeds, 6) in rad, and saturated steps (seeds, 6)."""
    rms, peak, saturated = [], [], []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        world = World(cfg, rng)
        dynamics = DynamicsModel.from_config(world.robot, cfg, rng)
        controller = JointController(world.robot, dynamics, cfg.controller)
        log = track(world, controller, reference_motion(world.robot), 0.8)
        rms.append(log.rms_error())
        peak.append(log.max_error())
        saturated.append(log.saturated_steps)
    return {"rms": np.array(rms), "max": np.array(peak), "saturated": np.array(saturated)}


def summarise(errors: dict[str, np.ndarray]) -> dict[str, list[float]]:
    mrad = 1e3
    return {
        "rms_median_mrad": (np.median(errors["rms"], 0) * mrad).round(3).tolist(),
        "rms_worst_mrad": (errors["rms"].max(0) * mrad).round(3).tolist(),
        "max_median_mrad": (np.median(errors["max"], 0) * mrad).round(3).tolist(),
        "max_worst_mrad": (errors["max"].max(0) * mrad).round(3).tolist(),
        "saturated_steps_total": errors["saturated"].sum(0).tolist(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="number of seeds (default 20)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    cfg = ScenarioConfig()
    no_ff = replace(cfg, controller=replace(cfg.controller, feedforward=False))
    report = {
        "seeds": args.seeds,
        "mismatch": [cfg.robot.mass_mismatch, cfg.robot.inertia_mismatch],
        "computed_torque_plus_pd": summarise(tracking_errors(cfg, range(args.seeds))),
        "pd_only_baseline": summarise(tracking_errors(no_ff, range(args.seeds))),
    }
    ct, pd = report["computed_torque_plus_pd"], report["pd_only_baseline"]
    print(f"Tracking the reference motion (1 rad / 0.4 s per joint), {args.seeds} seeds of")
    mass, inertia = cfg.robot.mass_mismatch, cfg.robot.inertia_mismatch
    print(f"+-{mass:.0%} mass / +-{inertia:.0%} inertia mismatch")
    print("                              joint1   joint2   joint3   joint4   joint5   joint6")
    for label, summary in (("computed torque + PD", ct), ("PD only (baseline)", pd)):
        for key in ("rms_median_mrad", "rms_worst_mrad", "max_median_mrad", "max_worst_mrad"):
            values = "".join(f"{v:9.3f}" for v in summary[key])
            print(f"  {label:20} {key[:-5]:>11}{values}")
    ratio = np.array(pd["max_worst_mrad"]) / np.array(ct["max_worst_mrad"])
    print(f"  worst max error, PD only / computed torque: {ratio.round(1).tolist()}")
    print(f"  saturated steps (computed torque): {ct['saturated_steps_total']}")
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
