"""What the commands share: the argparse types that check a flag's value and the parent
parsers of the common flags (what they read is `ballcatch.cli.inputs`). Every check runs before
a command does any work; `ballcatch.cli.app.main` turns a failed one (an `argparse` error or a
`ConfigError` naming the flag) into one line and exit 2."""

from __future__ import annotations

import argparse
import math
import reprlib
import typing
from collections.abc import Callable

from ballcatch.config import FORMER_SOURCE_NAMES, PERCEPTION_SOURCES

if typing.TYPE_CHECKING:
    pass

#: Upper limits of the count flags: more than anyone runs, and what a machine's memory holds.
MAX_THROWS, MAX_WORKERS = 1_000_000, 1024


class UsageError(Exception):
    """argparse's own error (an unknown flag, a value of the wrong type or out of range)."""


class Parser(argparse.ArgumentParser):
    """argparse whose errors reach `main` (one line, exit 2) instead of exiting with usage."""

    def error(self, message: str) -> typing.NoReturn:
        raise UsageError(f"{message} (see {self.prog} --help)")


# argparse types: a flag's value checked before the command runs


def count(low: int, high: int) -> Callable[[str], int]:
    """An argparse type: an integer in [low, high]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            message = f"expected an integer, got {reprlib.repr(text)}"
            raise argparse.ArgumentTypeError(message) from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in [{low}, {high}], got {value}")
        return value

    parse.__name__ = "count"
    return parse


def real(low: float, high: float, *, open_low: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number in [low, high] (``(low, high]`` with ``open_low``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            message = f"expected a number, got {reprlib.repr(text)}"
            raise argparse.ArgumentTypeError(message) from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, got {reprlib.repr(text)}")
        if value < low or value > high or (open_low and value == low):
            bounds = f"{'(' if open_low else '['}{low:g}, {high:g}]"
            raise argparse.ArgumentTypeError(f"must be in {bounds}, got {value:g}")
        return value

    parse.__name__ = "number"
    return parse


def comma_list(item: Callable[[str], typing.Any], what: str) -> Callable[[str], list]:
    """An argparse type: comma-separated values, each parsed by ``item`` (at least one)."""

    def parse(text: str) -> list:
        parts = [part.strip() for part in text.split(",")]
        if not text.strip() or any(not part for part in parts):
            raise argparse.ArgumentTypeError(f"expected comma-separated {what}, got {text!r}")
        return [item(part) for part in parts]

    parse.__name__ = what
    return parse


def one_of(choices: tuple[str, ...]) -> Callable[[str], str]:
    """An argparse type: one of ``choices``."""

    def parse(text: str) -> str:
        if text not in choices:
            raise argparse.ArgumentTypeError(f"expected one of {', '.join(choices)}, got {text!r}")
        return text

    return parse


def host_port(text: str) -> str:
    """An argparse type: ``HOST:PORT`` (or ``:PORT``), the port in 1..65535."""
    host, colon, port = text.rpartition(":")
    if not colon or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT with a port in 1-65535, got {text!r}")
    if any(c.isspace() for c in host):
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return text


seed_value = count(0, 2**63 - 1)
throw_count = count(1, MAX_THROWS)
worker_count = count(1, MAX_WORKERS)
position = real(-100.0, 100.0)  # m
speed = real(0.0, 30.0, open_low=True)  # m/s


# Parent parsers of the common flags


def _parent() -> Parser:
    return Parser(add_help=False)


def config_flag() -> Parser:
    """``--config FILE``: the scenario."""
    p = _parent()
    p.add_argument("--config", help="scenario TOML file (default: the built-in scenario)")
    return p


def out_flag(what: str, *, default: str | None = None) -> Parser:
    """``--out``: where the command writes ``what``; required unless it has a ``default``
    (``""``: optional, nothing written without it)."""
    p = _parent()
    if default is None:
        p.add_argument("--out", required=True, help=what)
    elif default:
        p.add_argument("--out", default=default, help=f"{what} (default: {default})")
    else:
        p.add_argument("--out", help=what)
    return p


def seed_flag(what: str = "seed", *, default: int | None = 0) -> Parser:
    """``--seed N`` in [0, 2^63 - 1]."""
    p = _parent()
    p.add_argument("--seed", type=seed_value, default=default, help=what)
    return p


def distribution_flag(what: str = "paper, close, human (spinning tosses) or a JSON file") -> Parser:
    """``--distribution NAME|FILE`` (default: paper)."""
    p = _parent()
    p.add_argument("--distribution", default="paper", help=what)
    return p


def n_flag(what: str, *, default: int | None = None) -> Parser:
    """``--n N``: a count of throws or episodes (required without a ``default``)."""
    p = _parent()
    p.add_argument("--n", type=throw_count, required=default is None, default=default, help=what)
    return p


def throws_or_n_flags() -> Parser:
    """``--throws FILE`` or ``--n N`` drawn from ``--distribution`` (one of the two required)."""
    p = distribution_flag()
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--throws", help="JSON Lines file of throws")
    source.add_argument("--n", type=throw_count, help="number of throws drawn from --distribution")
    return p


#: What every ``--perception`` help says: the default is the same for every command.
PERCEPTION_HELP = (
    "projected: the ball centre projected into both cameras plus the cameras' pixel noise "
    "(0.5 px unless the scenario says otherwise), no image; synthetic: drawn images and the "
    "colour tracker (about ten times less noisy); rendered: MuJoCo's images and the colour "
    "tracker; ideal: projected's former name (default: the scenario's [perception] source, "
    "projected unless the scenario says otherwise)"
)


def perception_flag() -> Parser:
    """``--perception SOURCE`` (None: the scenario's ``[perception] source``)."""
    p = _parent()
    p.add_argument(
        "--perception",
        type=lambda name: FORMER_SOURCE_NAMES.get(name, name),
        choices=PERCEPTION_SOURCES,
        metavar="{" + ",".join(PERCEPTION_SOURCES) + "}",
        help=PERCEPTION_HELP,
    )
    return p


def run_flags() -> Parser:
    """The flags every many-episode command shares: workers, backend, Ray address, progress."""
    p = _parent()
    p.add_argument("--workers", type=worker_count, help="parallel workers (default: all cores)")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--ray-address", help="an existing Ray cluster (default: start one)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


# Output paths, inputs and the scenario


def error_line(error: BaseException) -> str:
    """One line for an expected error: an `InputError` (its text names the file, field or
    flag) or an OSError (its path and what is wrong)."""
    if isinstance(error, OSError) and error.filename is not None:
        text = f"{error.filename}: {error.strerror or error}"
    else:
        text = str(error)
    return " ".join(text.split())  # one line, whatever the message held
