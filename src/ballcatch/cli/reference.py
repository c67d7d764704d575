"""The command-line reference, docs/cli.md, written from the parser itself so it cannot drift:
``python -m ballcatch.cli.reference > docs/cli.md`` (a test checks that the file is current)."""

from __future__ import annotations

import argparse
import os

from ballcatch.cli.app import build_parser
from ballcatch.cli.command import subcommands

#: The width the reference's help texts are wrapped at (argparse reads COLUMNS).
WIDTH = 100


def _sections(parser: argparse.ArgumentParser, name: str, level: int) -> list[str]:
    out = [f"{'#' * level} `{name}`", "", "```", parser.format_help().rstrip(), "```", ""]
    for child, sub in subcommands(parser).items():
        out += _sections(sub, f"{name} {child}", min(level + 1, 4))
    return out


def reference() -> str:
    """docs/cli.md: the top-level help, then every command's and subcommand's, in order."""
    columns = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(WIDTH)
    try:
        parser = build_parser()
        lines = [
            "# The `ballcatch` command line",
            "",
            "Every command and flag, as `--help` prints them (written by `python -m "
            "ballcatch.cli.reference > docs/cli.md`; a test checks it is current).",
            "",
            "```",
            parser.format_help().rstrip(),
            "```",
            "",
        ]
        for name, sub in subcommands(parser).items():
            lines += _sections(sub, f"ballcatch {name}", 2)
    finally:
        if columns is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = columns
    return "\n".join(lines)


if __name__ == "__main__":
    print(reference(), end="")
