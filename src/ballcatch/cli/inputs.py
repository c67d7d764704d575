"""What the commands read: output paths, the scenario, throws, recordings, run options.

Every check names the flag or file it refuses (`ballcatch.config.ConfigError`).
"""

from __future__ import annotations

import argparse
import typing
from pathlib import Path

from ballcatch.config import ConfigError, ScenarioConfig, load_config

if typing.TYPE_CHECKING:
    from ballcatch.evaluation.runner import RunOptions
    from ballcatch.recordings import Recording
    from ballcatch.sim.distributions import ThrowDistribution
    from ballcatch.sim.throws import Throw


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
    from ballcatch.evaluation.runner import throws_source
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


def run_options(args: argparse.Namespace, source: dict | None = None) -> RunOptions:
    """The `RunOptions` of a command with the run flags (`run_flags`): ``--seed``, the
    ``--perception`` if the command has it, ``--workers``, ``--backend``, ``--ray-address``,
    ``--no-progress``; ``source``: where the throws come from, for the manifest."""
    from ballcatch.evaluation.runner import RunOptions

    return RunOptions(
        seed=args.seed,
        perception=getattr(args, "perception", None),
        workers=args.workers,
        backend=args.backend,
        ray_address=args.ray_address,
        progress=not args.no_progress,
        source=source,
    )
