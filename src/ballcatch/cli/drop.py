"""``ballcatch drop-test``: the ball's restitution against floor and plate, measured in the
plant (`ballcatch.sim.drop_trial`)."""

from __future__ import annotations

import argparse

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group


def run(args: argparse.Namespace) -> int:
    """Measure the ball's restitution against floor and plate in the plant."""
    from ballcatch.sim.drop_trial import measure_restitution

    cfg = inputs.load(args.config)
    targets = {"floor": cfg.ball.restitution_floor, "plate": cfg.ball.restitution_plate}
    print("surface  impact [m/s]  c_r measured  target  error   apparent (absolute rebound)")
    for surface, target in targets.items():
        for speed in args.speeds:
            result = measure_restitution(cfg, surface, speed)
            error = result.restitution / target - 1.0
            print(
                f"{surface:7}  {speed:12.2f}  {result.restitution:12.4f}  {target:6.3f}  "
                f"{error:+6.2%}  {result.apparent:.4f}"
            )
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--speeds", type=common.speed, nargs="+",
                   default=[2.0, 3.0, 4.0, 5.0, 6.0], help="impact speeds, m/s")  # fmt: skip
    p.set_defaults(func=run)


COMMAND = Command(
    "drop-test",
    Group.TOOLS,
    "drop trials: the ball's restitution against floor and plate measured in the plant",
    add_arguments,
    parents=(common.config_flag(),),
)
