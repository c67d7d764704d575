"""``ballcatch throws``: throws drawn from a distribution, written as JSON Lines."""

from __future__ import annotations

import argparse

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group
from ballcatch.config import ScenarioConfig


def run(args: argparse.Namespace) -> int:
    """Draw throws from a distribution and write them as JSON Lines."""
    from ballcatch.sim.distributions import write_throws

    out = inputs.out_file("--out", args.out)
    throws = inputs.distribution(args.distribution).sample(args.n, args.seed)
    inputs.checked(ScenarioConfig(), throws, f"--distribution {args.distribution}")
    write_throws(throws, out)
    print(f"wrote {len(throws)} throws ({args.distribution}, seed {args.seed}) to {args.out}")
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.set_defaults(func=run)


COMMAND = Command(
    "throws",
    Group.TOOLS,
    "draw throws from a distribution (paper, close, human or a JSON file) as JSON Lines",
    add_arguments,
    parents=(
        common.distribution_flag(),
        common.n_flag("number of throws"),
        common.seed_flag(),
        common.out_flag("output .jsonl file"),
    ),
)
