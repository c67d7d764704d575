"""The registry: every ``ballcatch`` command, in the order of the top-level help.

A new command is a module of this package with a `ballcatch.cli.command.Command` called
``COMMAND`` and its name in `MODULES`.
"""

from __future__ import annotations

import importlib

from ballcatch.cli.command import Command

#: The command modules of `ballcatch.cli`, in the order of the top-level help.
MODULES = (
    "demo",
    "catch",
    "replay",
    "campaign",
    "faults",
    "oracle",
    "experiment",
    "render",
    "track",
    "make_videos",
    "coverage",
    "calibrate_ball",
    "throws",
    "lut",
    "plot",
    "drop",
    "impact",
)

COMMANDS: tuple[Command, ...] = tuple(
    importlib.import_module(f"ballcatch.cli.{module}").COMMAND for module in MODULES
)
