"""`Command`: what the registry needs of a command module (its name, group, sentence, parser)."""

from __future__ import annotations

import argparse
import enum
from collections.abc import Callable
from dataclasses import dataclass


class Group(enum.Enum):
    """The headings of the top-level help, in their order."""

    RUN = "run: catch balls in the closed loop"
    EVALUATE = "evaluate: campaigns and experiments over many throws"
    PERCEIVE = "perceive: cameras, videos and recorded flights"
    TOOLS = "tools: throws, look-up tables, figures and plant trials"


@dataclass(frozen=True)
class Command:
    """One ``ballcatch`` subcommand.

    Attributes:
        name: what the user types (``ballcatch NAME``).
        group: its heading in the top-level help (None: a subcommand of a family such as
            ``experiment``).
        summary: one sentence for the top-level help and the command's own.
        add_arguments: declares the command's own flags (or its subcommands) on its parser
            and sets ``func``, the handler ``(argparse.Namespace) -> exit status``.
        parents: parent parsers of the shared flags (`ballcatch.cli.common`), first in its
            help.
    """

    name: str
    group: Group | None
    summary: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    parents: tuple[argparse.ArgumentParser, ...] = ()


def add_commands(
    sub: argparse._SubParsersAction, commands: tuple[Command, ...], *, listed: bool = True
) -> None:
    """A parser per command under ``sub`` (the ``add_subparsers`` of ``ballcatch`` or of a
    family), in order; ``listed``: each with its sentence in the parent's help (the top level
    lists them by group instead)."""
    for command in commands:
        listing = {"help": command.summary} if listed else {}
        p = sub.add_parser(
            command.name, parents=list(command.parents), description=command.summary, **listing
        )
        command.add_arguments(p)


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The parsers of ``parser``'s subcommands by name, in order ({} for a leaf command)."""
    for action in parser._actions:  # argparse offers no public walk of its subparsers
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}
