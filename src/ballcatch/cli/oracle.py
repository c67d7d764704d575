"""``ballcatch oracle``: which throws the arm can catch at all (an offline search)."""

from __future__ import annotations

import argparse

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group


def run(args: argparse.Namespace) -> int:
    """Which throws this arm can catch at all: a thorough offline search with the true flight."""
    from ballcatch.evaluation.oracle import run_oracle

    cfg = inputs.load(args.config)
    out = inputs.out_dir("--out", args.out)
    throws, source = inputs.throws_from_args(args, cfg)
    run = inputs.run_options(args, source)
    summary = run_oracle(out, cfg, run, throws=throws, replay=args.replay)
    share, (low, high) = summary["catchable_share"], summary["catchable_share_ci95"]
    print(
        f"ballcatch oracle: {summary['catchable']} of {summary['n']} throws catchable"
        + ("" if share is None else f" ({share:.1%}, 95 % CI {low:.1%}-{high:.1%})")
    )
    for name, count in summary["by_strategy"].items():
        print(f"  {count:5} x {name}")
    for reason, count in list(summary["reasons"].items())[:6]:
        print(f"  {count:5} x not catchable: {reason}")
    replay = summary["replay"]
    if replay["n"]:
        print(
            f"  replayed in the plant: {replay['caught']} of {replay['n']} caught "
            f"({replay['caught_share']:.1%})"
        )
    print(f"  wrote {out / 'oracle.jsonl'} and {out / 'oracle_summary.json'}")
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--replay", action="store_true", help="run each catchable plan in the plant (check)"
    )
    p.set_defaults(func=run)


COMMAND = Command(
    "oracle",
    Group.EVALUATE,
    "which throws the arm can catch at all: a thorough offline search with the true flight",
    add_arguments,
    parents=(
        common.config_flag(),
        common.throws_or_n_flags(),
        common.seed_flag("seed of the throws and the replays"),
        common.out_flag("output directory"),
        common.run_flags(),
    ),
)
