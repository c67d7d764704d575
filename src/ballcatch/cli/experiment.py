"""``ballcatch experiment``: the paper's experiments and this project's own (its subcommands,
the grid ones in `ballcatch.cli.experiment_grid`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group, add_commands
from ballcatch.cli.experiment_grid import ENVELOPE, MISMATCH, SWEEP
from ballcatch.config import ConfigError

#: `ballcatch.ball_calibration.GRAVITY_MODES` (not imported: scipy would load on every command).
GRAVITY_MODES = ("auto", "fit", "fixed")


def run_prediction(args: argparse.Namespace) -> int:
    """The Fig. 4 experiment: prediction error 0.5 s ahead, T_s = 50 and 100 ms."""
    from ballcatch.evaluation.prediction_experiment import write_prediction_experiment

    cfg = inputs.load(args.config)
    out = inputs.out_dir("--out", args.out)
    report = write_prediction_experiment(cfg, out, args.throws, args.seed)
    print(f"{report['throws']} throws, prediction 0.5 s after t_b (|predicted - reference|, m)")
    print("estimator  T_s    reference  axis   median    p95     n")
    for case in report["cases"]:
        median = "-" if case["median_m"] is None else f"{case['median_m']:.4f}"
        p95 = "-" if case["p95_m"] is None else f"{case['p95_m']:.4f}"
        print(
            f"{case['estimator']:9}  {case['T_s']:.2f}  {case['reference']:9}  {case['axis']:4}  "
            f"{median:>7}  {p95:>7}  {case['n']:4d}"
        )
    print(f"wrote {out / 'prediction.json'} and {out / 'fig4_prediction.png'}")
    return 0


def _prediction_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--throws", type=common.throw_count, default=40,
                   help="number of throws (default 40)")  # fmt: skip
    p.set_defaults(func=run_prediction)


def run_real_flights(args: argparse.Namespace) -> int:
    """Every estimator on recorded flights: deviations after T_s and before the end."""
    from ballcatch.evaluation.real_flights import run_real_flights

    if args.gravity is not None and not args.calibrated:
        raise ConfigError("--gravity", "applies to the calibrated figures: add --calibrated")
    cfg = inputs.load(args.config)
    out = inputs.out_dir("--out", args.out)
    paths = list(inputs.recordings("--data", args.data))
    report = run_real_flights(
        paths,
        out,
        cfg,
        args.rate,
        args.noise,
        args.seed,
        calibrated=args.calibrated,
        gravity=args.gravity or "auto",
    )
    print(f"real flights: {len(report['segments'])} free-flight segments from {len(paths)} files")
    tables = [("", report["table"])]
    if args.calibrated:
        tables.append((" [ball calibrated, leave-one-out]", report["calibrated"]["table"]))
    for suffix, table in tables:
        for case, title in (("after_Ts", "0.5 s after T_s (or the end)"),
                            ("before_end", "at the end, updated until")):  # fmt: skip
            print(f"  median |deviation| [mm] {title}{suffix}:")
            for label, row in table[case].items():
                mm = {axis: value * 1e3 for axis, value in row["median"].items()}
                print(f"    {label:28} x {mm['x']:5.1f}  y {mm['y']:5.1f}  z {mm['z']:5.1f}")
    print(f"  wrote {Path(args.out) / 'real_flights.json'} and a plot per segment")
    return 0


def _real_flights_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", required=True, help="directory of .tsv (Qualisys) / .csv files")
    p.add_argument("--rate", type=common.real(0.0, 100_000.0, open_low=True), default=150.0,
                   help="resampling rate, Hz")  # fmt: skip
    p.add_argument("--noise", type=common.real(0.0, 1.0), default=0.0,
                   help="added measurement noise, m")  # fmt: skip
    p.add_argument("--calibrated", action="store_true",
                   help="also with the ball calibrated on the others (leave-one-out)")  # fmt: skip
    p.add_argument("--gravity", choices=GRAVITY_MODES, default=None,
                   help="with --calibrated: fit an effective gravity when the fitted "
                        "flights support it (auto, the default), always or never")  # fmt: skip
    p.set_defaults(func=run_real_flights)


PREDICTION = Command(
    "prediction",
    None,
    "Fig. 4: prediction 0.5 s ahead for T_s 50/100 ms",
    _prediction_arguments,
    parents=(common.config_flag(), common.out_flag("output directory"), common.seed_flag()),
)
REAL_FLIGHTS = Command(
    "real-flights",
    None,
    "every estimator on recorded real ball flights",
    _real_flights_arguments,
    parents=(common.config_flag(), common.out_flag("output directory"), common.seed_flag()),
)

#: The experiments, in the order of ``ballcatch experiment --help``.
EXPERIMENTS = (PREDICTION, ENVELOPE, SWEEP, MISMATCH, REAL_FLIGHTS)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_commands(p.add_subparsers(dest="experiment", required=True), EXPERIMENTS)


COMMAND = Command(
    "experiment",
    Group.EVALUATE,
    "the experiments: prediction (Fig. 4), envelope, sweep (compliant mounts), mismatch "
    "(drag and spin off the prior), real-flights",
    add_arguments,
)
