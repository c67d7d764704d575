"""``ballcatch render``: pictures of the scene from both stereo cameras and the overview."""

from __future__ import annotations

import argparse

import numpy as np

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group


def run(args: argparse.Namespace) -> int:
    """Picture of the scene from both stereo cameras and the overview camera."""
    from ballcatch.sim.render import write_scene_pictures
    from ballcatch.sim.throws import Throw
    from ballcatch.sim.world import World

    cfg = inputs.load(args.config)
    out = inputs.out_dir("--out", args.out)
    inputs.checked(cfg, [Throw(np.array(args.ball), np.zeros(3))], "--ball")
    world = World(cfg, np.random.default_rng(cfg.seed))
    world.reset(ball_position=args.ball)
    paths = write_scene_pictures(world, out)
    for name, path in paths.items():
        print(f"{name:>9}: {path}")
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--ball",
        type=common.position,
        nargs=3,
        default=[0.5, 1.0, 1.3],
        metavar=("X", "Y", "Z"),
        help="ball position, m (default: 0.5 1.0 1.3)",
    )
    p.set_defaults(func=run)


COMMAND = Command(
    "render",
    Group.PERCEIVE,
    "pictures of the scene (a ball held still) from both stereo cameras and the overview",
    add_arguments,
    parents=(common.config_flag(), common.out_flag("output directory")),
)
