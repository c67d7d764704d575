"""``ballcatch calibrate-ball``: the ball's drag (and an effective gravity) fitted to recorded
flights, written as a scenario's ``[ball]``."""

from __future__ import annotations

import argparse

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group
from ballcatch.cli.experiment import GRAVITY_MODES
from ballcatch.config import ConfigError, load_config


def run(args: argparse.Namespace) -> int:
    """Fit the ball's drag (and an effective gravity) to recorded flights; write ``[ball]``."""
    import tomli_w

    from ballcatch.atomic import write_atomic
    from ballcatch.ball_calibration import ball_section, calibrate, fits_gravity
    from ballcatch.recordings import free_flights

    cfg = inputs.load(args.config)
    out = inputs.out_file("--out", args.out)
    recordings = inputs.recordings("--data", args.data)
    segments = [
        s
        for recording in recordings.values()
        for s in free_flights(recording, gravity=cfg.world.gravity)
        if s.duration >= args.min_duration
    ]
    if not segments:
        raise ConfigError("--data", f"{args.data}: no free flight of {args.min_duration:g} s")
    result = calibrate(segments, cfg.world.gravity)
    radius = cfg.ball.radius if args.radius is None else args.radius
    mass = cfg.ball.mass if args.mass is None else args.mass
    joint = result["joint"]
    with_gravity = fits_gravity(args.gravity, joint["gravity"], cfg.world.gravity)
    k = joint["k"] if with_gravity else result["k"]
    data = {"ball": ball_section(k["value"], radius, mass, cfg.world.air_density)}
    if with_gravity:
        data["world"] = {"gravity": joint["gravity"]["value"]}
    header = (
        f"# ballcatch calibrate-ball over {len(segments)} free flights of {args.data}\n"
        f"# k = {k['value']:.5f} +- {k['se']:.5f} 1/m (spread across flights "
        f"{k['spread']:.5f}); gravity "
        + (f"fitted {joint['gravity']['value']:.3f} +- {joint['gravity']['se']:.3f} m/s^2\n"
           if with_gravity else f"fixed at {cfg.world.gravity:g} m/s^2\n")
    )  # fmt: skip
    write_atomic(out, header + tomli_w.dumps(data))
    load_config(out)  # what was written loads
    print(f"calibrate-ball: {len(segments)} free flights from {len(recordings)} files")
    c_d = data["ball"]["drag_coefficient"]
    print(f"  k = {k['value']:.5f} +- {k['se']:.5f} 1/m  (C_d {c_d:.4f} for r {radius:g} m, "
          f"m {mass:g} kg)")  # fmt: skip
    g = joint["gravity"]
    print(f"  effective gravity {g['value']:.3f} +- {g['se']:.3f} m/s^2 "
          f"({'written' if with_gravity else 'not written'})")  # fmt: skip
    print(f"  wrote {out}")
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", required=True, help="directory of .tsv (Qualisys) / .csv files")
    p.add_argument("--radius", type=common.real(0.0, 0.5, open_low=True),
                   help="ball radius, m (default: the scenario's)")  # fmt: skip
    p.add_argument("--mass", type=common.real(0.0, 20.0, open_low=True),
                   help="ball mass, kg (default: the scenario's)")  # fmt: skip
    p.add_argument("--gravity", choices=GRAVITY_MODES, default="auto",
                   help="write the fitted gravity: if significant, always, never")  # fmt: skip
    p.add_argument("--min-duration", type=common.real(0.05, 10.0), default=0.35,
                   help="shortest free flight used, s")  # fmt: skip
    p.set_defaults(func=run)


COMMAND = Command(
    "calibrate-ball",
    Group.PERCEIVE,
    "fit the ball's drag (and an effective gravity) to recorded flights; writes [ball]",
    add_arguments,
    parents=(common.config_flag(), common.out_flag("the TOML to write ([ball], maybe [world])")),
)
