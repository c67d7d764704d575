"""``ballcatch lut build``: the manipulability look-up table, built or found up to date."""

from __future__ import annotations

import argparse

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group, add_commands


def run_build(args: argparse.Namespace) -> int:
    """Build (or find up to date) the manipulability look-up table."""
    import time

    from ballcatch.planning.lut import GridSpec, load_or_build, table_path
    from ballcatch.robot import robot_from_config

    cfg = inputs.load(args.config)
    robot = robot_from_config(cfg.robot)
    directory = inputs.out_dir("--dir", args.dir) if args.dir else None
    grid = GridSpec.from_config(cfg)  # the scenario's [catch_region]
    path = table_path(robot, grid, directory)
    fresh = not path.is_file()
    start = time.perf_counter()
    table = load_or_build(robot, grid, directory=directory)
    took = time.perf_counter() - start
    reachable = float((table.score > 0).mean())
    print(f"{'built' if fresh else 'up to date'}: {path} ({took:.1f} s)")
    print(f"  {table.score.size} poses, {reachable:.0%} reachable, w_d,max = {table.wd_max:.4f}")
    return 0


def _build_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dir", help="cache directory (default $BALLCATCH_CACHE or ~/.cache/ballcatch)")
    p.set_defaults(func=run_build)


BUILD = Command(
    "build",
    None,
    "build the w_j + w_d table (cached)",
    _build_arguments,
    parents=(common.config_flag(),),
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_commands(p.add_subparsers(dest="lut", required=True), (BUILD,))


COMMAND = Command(
    "lut",
    Group.TOOLS,
    "look-up tables of the selection criteria: build the scenario's manipulability table",
    add_arguments,
)
