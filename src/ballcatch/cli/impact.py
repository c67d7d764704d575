"""``ballcatch impact-test``: impact trials of the scenario's end effector (and the rigid plate)
in the plant (`ballcatch.sim.impact_trial`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group
from ballcatch.config import ConfigError, replace


def run(args: argparse.Namespace) -> int:
    """Impact trials of the scenario's end effector (and the rigid plate): effective
    restitution, peak force and travel against impact speed and mismatch."""
    from ballcatch.sim.impact_trial import impact_sweep, plot_impact

    cfg = inputs.load(args.config)
    if args.out:
        inputs.out_dir("--out", args.out)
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


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--speeds", type=common.speed, nargs="+", default=[1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
                   help="impact speeds onto the held plate, m/s")  # fmt: skip
    p.add_argument("--mismatches", type=common.speed, nargs="+", default=[1.0, 1.5, 2.0, 2.5],
                   help="relative speeds left by a plate moving down, m/s")  # fmt: skip
    p.add_argument("--moving-speed", type=common.speed, default=3.0,
                   help="the ball's speed in the moving-plate tests, m/s")  # fmt: skip
    p.add_argument("--no-rigid", action="store_true", help="only the scenario's end effector")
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
