"""The ``ballcatch`` parser, built from the registry, and `main`."""

from __future__ import annotations

import argparse
import sys
import textwrap
from importlib.metadata import PackageNotFoundError, version

from ballcatch.cli.command import Group, add_commands
from ballcatch.cli.commands import COMMANDS
from ballcatch.cli.common import Parser, UsageError, error_line
from ballcatch.config import InputError

DESCRIPTION = (
    "ballcatch: a simulated six-axis arm with a plate catches a thrown ball without grasping "
    "it (MuJoCo; stereo perception, flight estimation, catch planning and control in the "
    "loop)."
)


def _version() -> str:
    try:
        return version("ballcatch")
    except PackageNotFoundError:  # run from a source tree that was never installed
        from ballcatch import __version__

        return __version__


def _command_list() -> str:
    """The commands under their group headings, a sentence each."""
    width = max(len(c.name) for c in COMMANDS) + 4
    lines = []
    for group in Group:
        lines.append(f"{group.value}:")
        for c in (c for c in COMMANDS if c.group is group):
            lines += textwrap.wrap(
                c.summary,
                100,
                initial_indent=f"  {c.name:{width - 2}}",
                subsequent_indent=" " * width,
            )
        lines.append("")
    return "\n".join(lines) + "`ballcatch COMMAND --help` lists a command's flags."


def build_parser() -> argparse.ArgumentParser:
    """The whole command line: one subparser per registered command."""
    parser = Parser(
        prog="ballcatch",
        description=textwrap.fill(DESCRIPTION, 100),
        epilog=_command_list(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"ballcatch {_version()}")
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="command", help="one of the commands below"
    )
    add_commands(sub, COMMANDS, listed=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    """The command line. Every error a user's input can cause (a bad file, field or flag)
    ends with exit status 2 and one line ``ballcatch: error: ...`` on stderr; argparse's own
    (an unknown flag, a value of the wrong type or out of range) exit 2 the same way."""
    try:
        args = build_parser().parse_args(argv)
    except UsageError as error:
        print(f"ballcatch: error: {error}", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except (InputError, OSError) as error:
        print(f"ballcatch: error: {error_line(error)}", file=sys.stderr)
        return 2
