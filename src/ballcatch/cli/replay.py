"""``ballcatch replay``: an interactive 3-D replay page of a catch directory."""

from __future__ import annotations

import argparse
from pathlib import Path

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group


def run(args: argparse.Namespace) -> int:
    """Write the replay page of ``args.dir`` and say where."""
    from ballcatch.evaluation.replay import write_replay

    out = None if args.out is None else inputs.out_file("--out", args.out)
    page = write_replay(Path(args.dir), out, args.frames)
    print(f"ballcatch replay: wrote {page} (open it in a browser; it needs no network)")
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", metavar="DIR", help="a catch directory (written by catch or demo)")
    p.add_argument("--out", help="the page to write (default: DIR/replay.html)")
    p.add_argument(
        "--frames",
        type=common.count(2, 2000),
        default=200,
        help="the most animation frames, evenly spaced over the log (default 200)",
    )
    p.set_defaults(func=run)


COMMAND = Command(
    "replay",
    Group.RUN,
    "an interactive 3-D replay of a catch directory: one self-contained HTML page (ball, "
    "plate, arm, contacts, a time slider)",
    add_arguments,
)
