"""What the commands share: the argparse types that check a flag's value, the parent parsers of
the common flags, the output-path checks and the loaders of scenarios, throws and recordings.
Every check runs before a command does any work; `ballcatch.cli.app.main` turns a failed one
(an `argparse` error or a `ConfigError` naming the flag) into one line and exit 2."""

from __future__ import annotations

import argparse
import math
import reprlib
import typing
from collections.abc import Callable
from pathlib import Path

from ballcatch.config import ConfigError, ScenarioConfig, load_config

if typing.TYPE_CHECKING:
    from ballcatch.recordings import Recording
    from ballcatch.sim.distributions import ThrowDistribution
    from ballcatch.sim.throws import Throw

#: Upper limits of the count flags: more than anyone runs, and what a machine's memory holds.
MAX_THROWS, MAX_WORKERS = 1_000_000, 1024

#: The image sources of ``--perception`` (`ballcatch.sim.imaging.SOURCES`; listed here so that
#: the parser does not import the simulation) and their former names (`FORMER_NAMES` there).
PERCEPTION_SOURCES = ("projected", "synthetic", "rendered")
FORMER_SOURCE_NAMES = ("ideal",)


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


def distribution_flag(what: str = "paper, close or a JSON file") -> Parser:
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
        choices=(*PERCEPTION_SOURCES, *FORMER_SOURCE_NAMES),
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


def out_dir(flag: str, path: str | Path) -> Path:
    """An output directory: refused (before any work) when it exists and is not a directory."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(flag, f"{path} exists and is not a directory")
    return path


def out_file(flag: str, path: str | Path) -> Path:
    """An output file: refused when it is a directory or its directory does not exist."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(flag, f"{path} is a directory, not a file")
    if not path.parent.is_dir():
        raise ConfigError(flag, f"{path}: the directory {path.parent} does not exist")
    return path


def read_json_input(name: str) -> object:
    """A JSON input file; errors name the file."""
    from ballcatch.sim.throws import read_json

    return read_json(name)


def load(path: str | None) -> ScenarioConfig:
    """The scenario of ``--config`` (the built-in one without it)."""
    return load_config(path) if path else ScenarioConfig()


def checked(cfg: ScenarioConfig, throws: list[Throw], source: str) -> list[Throw]:
    """``throws`` once more against the scenario (`ballcatch.sim.throws.check_throws`: schema,
    ball overrides, a start in free space) before any episode runs; returns them."""
    from ballcatch.sim.throws import check_throws

    check_throws(cfg, throws, source)
    return throws


def distribution(name: str) -> ThrowDistribution:
    """A known distribution by name or one from a JSON file (errors name the file and field)."""
    from ballcatch.sim.distributions import DISTRIBUTIONS, load_distribution

    if name in DISTRIBUTIONS:
        return DISTRIBUTIONS[name]
    if not Path(name).exists():
        raise ConfigError(
            "--distribution",
            f"{name!r} is neither a known one ({', '.join(DISTRIBUTIONS)}) nor a file",
        )
    return load_distribution(name)


def throws_from_args(args: argparse.Namespace, cfg: ScenarioConfig) -> tuple[list[Throw], dict]:
    """The throws of a command with (--throws FILE | --n N --distribution D --seed S), checked
    against the scenario ``cfg`` (`checked`), and their source for the run's manifest."""
    from ballcatch.evaluation.campaign import throws_source
    from ballcatch.sim.distributions import read_throws

    if args.throws:
        return checked(cfg, read_throws(args.throws), args.throws), throws_source(path=args.throws)
    drawn = distribution(args.distribution)
    throws = drawn.sample(args.n, args.seed)
    return checked(cfg, throws, f"--distribution {args.distribution}"), throws_source(drawn)


def recordings(flag: str, data: str) -> dict[Path, Recording]:
    """The .tsv/.csv recordings of a directory, each read (errors name the line) before any
    output: ``{path: Recording}`` in path order."""
    from ballcatch.recordings import read_recording

    folder = Path(data)
    paths = sorted([*folder.glob("*.tsv"), *folder.glob("*.csv")]) if folder.is_dir() else []
    if not paths:
        raise ConfigError(flag, f"{folder}: no .tsv or .csv recordings")
    return {path: read_recording(path) for path in paths}


def error_line(error: BaseException) -> str:
    """One line for an expected error: an `InputError` (its text names the file, field or
    flag) or an OSError (its path and what is wrong)."""
    if isinstance(error, OSError) and error.filename is not None:
        text = f"{error.filename}: {error.strerror or error}"
    else:
        text = str(error)
    return " ".join(text.split())  # one line, whatever the message held
