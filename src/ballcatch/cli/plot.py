"""``ballcatch plot``: figures (Fig. 3's manipulability, envelopes side by side)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group, add_commands
from ballcatch.config import ConfigError


def run_manipulability(args: argparse.Namespace) -> int:
    """Fig. 3: normalised w_d over yz-planes."""
    from ballcatch.planning.figures import plot_manipulability
    from ballcatch.planning.lut import GridSpec, load_or_build
    from ballcatch.robot import robot_from_config

    cfg = inputs.load(args.config)
    out = inputs.out_dir("--out", args.out)
    table = load_or_build(robot_from_config(cfg.robot), GridSpec.from_config(cfg))
    path = plot_manipulability(table, args.x, out / "fig3_manipulability.png")
    print(f"wrote {path}")
    return 0


def _manipulability_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--x", type=common.position, nargs="+", default=[0.45, 0.50, 0.55],
                   help="planes, m")  # fmt: skip
    p.set_defaults(func=run_manipulability)


def run_envelopes(args: argparse.Namespace) -> int:
    """Several envelope.json files side by side (e.g. the rigid and the compliant plate)."""
    from ballcatch.evaluation.envelope import plot_envelopes

    labels = args.labels or [Path(f).parent.name for f in args.envelopes]
    if len(labels) != len(args.envelopes):
        raise ConfigError("--labels", f"need one per envelope ({len(args.envelopes)})")
    out = inputs.out_file("--out", args.out)
    summaries = {}
    for label, name in zip(labels, args.envelopes, strict=True):
        summary = inputs.read_json_input(name)
        if not (isinstance(summary, dict) and isinstance(summary.get("bins"), list)
                and "n_per_bin" in summary):  # fmt: skip
            raise ConfigError("", "not an envelope.json (no bins or n_per_bin)", file=name)
        summaries[label] = summary
    path = plot_envelopes(summaries, out)
    print(f"wrote {path}")
    return 0


def _envelopes_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("envelopes", nargs="+", help="envelope.json files (the same throws)")
    p.add_argument("--labels", nargs="+", help="a title per envelope (default: its folder)")
    p.set_defaults(func=run_envelopes)


MANIPULABILITY = Command(
    "manipulability",
    None,
    "Fig. 3: w_d over yz-planes",
    _manipulability_arguments,
    parents=(common.config_flag(), common.out_flag("output directory")),
)
ENVELOPES = Command(
    "envelopes",
    None,
    "envelope.json files side by side",
    _envelopes_arguments,
    parents=(common.out_flag("the PNG to write"),),
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_commands(p.add_subparsers(dest="plot", required=True), (MANIPULABILITY, ENVELOPES))


COMMAND = Command(
    "plot",
    Group.TOOLS,
    "figures: Fig. 3's manipulability over yz-planes, envelope.json files side by side",
    add_arguments,
)
