"""``ballcatch impact-test``: impact trials of the scenario's end effector (and the rigid plate)
in the plant (`ballcatch.sim.impact_trial`)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group
from ballcatch.config import ConfigError, replace


def run(args: argparse.Namespace) -> int:
    """Impact trials of the scenario's end effector (and the rigid plate): effective
    restitution, peak force and travel against impact speed and mismatch; with ``--spin``
    spinning balls on the held plate against the bounce law."""
    from ballcatch.sim.impact_trial import impact_sweep, plot_impact

    cfg = inputs.load(args.config)
    if args.out:
        inputs.out_dir("--out", args.out)
    if args.spin:
        return _run_spin(cfg, args)
    if any(m >= args.moving_speed for m in args.mismatches):
        raise ConfigError("--mismatches", f"must be below --moving-speed {args.moving_speed}")
    setups = {cfg.robot.end_effector: cfg}
    if cfg.robot.end_effector != "rigid" and not args.no_rigid:
        rigid = replace(cfg, robot=replace(cfg.robot, end_effector="rigid"))
        setups = {"rigid": rigid, **setups}
    results = {}
    print("plate      v [m/s]  plate [m/s]  mismatch  e_eff   c_r contact  peak F [N]  "
          "travel [mm]  bounces")  # fmt: skip
    for label, setup in setups.items():
        try:
            rows = impact_sweep(setup, args.speeds, args.mismatches, args.moving_speed)
        except ValueError as error:
            raise ConfigError("--speeds", str(error)) from None
        results[label] = rows
        for r in rows:
            bottom = " (bottomed)" if r.bottomed else ""
            print(
                f"{label:9}  {r.impact_speed:7.2f}  {r.plate_speed:11.2f}  {r.mismatch:8.2f}  "
                f"{r.restitution:5.3f}   {r.contact_restitution:11.3f}  {r.peak_force:10.0f}  "
                f"{1000 * r.travel:11.1f}  {r.bounces:7d}{bottom}"
            )
    if args.out:
        out = Path(args.out)
        from ballcatch.atomic import write_json

        out.mkdir(parents=True, exist_ok=True)
        data = {label: [r.as_dict() for r in rows] for label, rows in results.items()}
        write_json(out / "impact.json", data)
        plot_impact(results, out / "impact.png")
        print(f"  wrote {out / 'impact.json'} and {out / 'impact.png'}")
    return 0


def _run_spin(cfg, args: argparse.Namespace) -> int:
    """Spin trials (`ballcatch.sim.spin_trial.spin_sweep`): per rate, axis and incidence the
    contact point's slip, the plant's tangential restitution and the exit velocity along the
    plate and spin of the plant beside the law's with the fitted e_t."""
    from ballcatch.sim.spin_trial import spin_sweep

    try:
        results, e_t = spin_sweep(cfg, args.spin_speed, args.spin_rps, args.incidences)
    except ValueError as error:
        raise ConfigError("--incidences", str(error)) from None
    print(f"spinning ball on the held plate at {args.spin_speed:g} m/s: the plant's tangential "
          f"restitution e_t = {e_t:.3f} (median; the law's columns use it)")  # fmt: skip
    print("rev/s  axis  incid.  slip [m/s]  e_t plant  v_x, v_y after [m/s]: plant | law"
          "      spin after [rad/s]: plant | law")  # fmt: skip
    for r in results:
        rate = float(np.linalg.norm(r.spin)) / (2 * np.pi)
        axis = "-" if rate == 0 else ("x" if abs(r.spin[0]) > abs(r.spin[1]) else "y")
        k = 0 if axis != "y" else 1  # the spin component that slips
        v, law = r.velocity_after, r.law_velocity_after
        print(f"{rate:5.1f}  {axis:>4}  {r.incidence_deg:6.0f}  {r.slip_before:10.2f}  "
              f"{r.tangential_restitution:9.3f}  {v[0]:6.3f} {v[1]:6.3f} | {law[0]:6.3f} "
              f"{law[1]:6.3f}  {r.spin_after[k]:8.2f} | {r.law_spin_after[k]:6.2f}")  # fmt: skip
    if args.out:
        from ballcatch.atomic import write_json

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "spin.json", {"tangential_restitution": e_t,
                                       "trials": [r.as_dict() for r in results]})  # fmt: skip
        print(f"  wrote {out / 'spin.json'}")
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--speeds", type=common.speed, nargs="+", default=[1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
                   help="impact speeds onto the held plate, m/s")  # fmt: skip
    p.add_argument("--mismatches", type=common.speed, nargs="+", default=[1.0, 1.5, 2.0, 2.5],
                   help="relative speeds left by a plate moving down, m/s")  # fmt: skip
    p.add_argument("--moving-speed", type=common.speed, default=3.0,
                   help="the ball's speed in the moving-plate tests, m/s")  # fmt: skip
    p.add_argument("--no-rigid", action="store_true", help="only the scenario's end effector")
    p.add_argument("--spin", action="store_true",
                   help="spin trials instead: spinning balls on the held plate against the "
                   "bounce law (ballcatch.spin_bounce)")  # fmt: skip
    p.add_argument("--spin-rps", type=float, nargs="+", default=[0.0, 1.0, 2.0, 3.0, 5.0],
                   help="with --spin: spin rates, rev/s")  # fmt: skip
    p.add_argument("--incidences", type=float, nargs="+", default=[0.0, 20.0, 40.0],
                   help="with --spin: incidence from the plate's normal, deg")  # fmt: skip
    p.add_argument("--spin-speed", type=common.speed, default=4.0,
                   help="with --spin: the ball's speed at the contact, m/s")  # fmt: skip
    p.set_defaults(func=run)


COMMAND = Command(
    "impact-test",
    Group.TOOLS,
    "impact trials: restitution, peak force and travel of the end effector against impact "
    "speed and mismatch",
    add_arguments,
    parents=(
        common.config_flag(),
        common.out_flag("directory for impact.json and impact.png", default=""),
    ),
)
