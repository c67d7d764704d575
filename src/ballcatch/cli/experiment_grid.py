"""The experiments over a grid of settings on the same throws: ``ballcatch experiment
envelope``, ``sweep`` and ``mismatch``."""

from __future__ import annotations

import argparse
import typing

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command
from ballcatch.config import ConfigError, EstimationConfig, ScenarioConfig, field_choices

if typing.TYPE_CHECKING:
    from ballcatch.evaluation.runner import RunOptions

#: `ballcatch experiment mismatch --estimators` (``[estimation] estimator``'s choices)
ESTIMATOR_NAMES = field_choices(EstimationConfig, "estimator")


def _grid_run(args: argparse.Namespace, cfg: ScenarioConfig) -> tuple[list, RunOptions]:
    """A grid experiment's ``--n`` throws of ``--distribution`` (seeded with ``--seed``,
    checked against the scenario) and its run flags (`ballcatch.evaluation.grid`)."""
    from ballcatch.evaluation.runner import throws_source

    distribution = inputs.distribution(args.distribution)
    throws = inputs.checked(cfg, distribution.sample(args.n, args.seed),
                            f"--distribution {args.distribution}")  # fmt: skip
    run = inputs.run_options(args, throws_source(distribution))
    return throws, run


def run_envelope(args: argparse.Namespace) -> int:
    """The catch envelope: the oracle's share and both planners' rates per arrival speed."""
    from ballcatch.evaluation.envelope import run_envelope, speed_edges

    cfg = inputs.load(args.config)
    out = inputs.out_dir("--out", args.out)
    try:
        speed_edges(args.top_speed)
    except ValueError as error:
        raise ConfigError("--top-speed", str(error).partition(": ")[2]) from None
    run = inputs.run_options(args)
    summary = run_envelope(out, cfg, run, n_per_bin=args.n_per_bin, kinds=tuple(args.kinds),
                           top_speed=args.top_speed)  # fmt: skip
    print(
        f"catch envelope, {summary['robot']}, {summary['n_per_bin']} throws per bin, "
        f"{summary['perception']} perception (share of throws, %):"
    )
    print("  speed [m/s]   catchable   default   paper")
    for b in summary["bins"]:
        shares = [b["oracle"]["share"], b["default"]["rate"], b["paper"]["rate"]]
        cells = ["   n/a" if x is None else f"{100 * x:6.0f}" for x in shares]
        speeds = f"{b['speed_low']:.1f}-{b['speed_high']:.1f}"
        print(f"  {speeds}      {cells[0]}     {cells[1]}  {cells[2]}")
    print(f"  wrote {out / 'envelope.json'} and {out / 'envelope.png'}")
    return 0


def _envelope_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n-per-bin", type=common.throw_count, default=20,
                   help="throws per 0.5 m/s bin")  # fmt: skip
    p.add_argument("--kinds", nargs="+", choices=("oracle", "paper", "default"),
                   default=["oracle", "paper", "default"],
                   help="what to run per throw (default: all three)")  # fmt: skip
    p.add_argument("--top-speed", type=common.real(0.0, 50.0), default=6.5,
                   help="last arrival-speed bin edge, m/s (bins of 0.5 m/s from 2.5)")  # fmt: skip
    p.set_defaults(func=run_envelope)


def run_sweep(args: argparse.Namespace) -> int:
    """A grid of compliant-mount settings on the same seeded throws: sweep.json, sweep.png."""
    from ballcatch.evaluation.sweep import grid, run_sweep

    cfg = inputs.load(args.config)
    out = inputs.out_dir("--out", args.out)
    try:
        points = grid(args.stiffness, args.damping, args.travel, rigid=not args.no_rigid)
    except ValueError as error:
        raise ConfigError("--stiffness/--damping/--travel", str(error)) from None
    throws, run = _grid_run(args, cfg)
    summary = run_sweep(out, cfg, run, throws=throws, points=points)
    print(f"mount sweep, {summary['n_throws']} {args.distribution} throws per setting:")
    print("  setting                  allowance [m/s]  caught   rate (95 % CI)")
    for r in summary["points"]:
        low, high = r["ci95"]
        rate = "n/a" if r["rate"] is None else f"{100 * r['rate']:5.1f} %"
        print(
            f"  {r['key']:24} {r['allowance']:15.2f}  {r['caught']:3d}/{r['n']:<3d}  {rate} "
            f"({100 * low:.0f}-{100 * high:.0f})"
        )
    print(f"  best: {summary['best']}")
    print(f"  wrote {out / 'sweep.json'} and {out / 'sweep.png'}")
    return 0


def _sweep_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--stiffness", type=common.real(0.0, 1e7), nargs="+",
                   default=[500.0, 1000.0, 2000.0], help="spring rates, N/m")  # fmt: skip
    p.add_argument("--damping", type=common.real(0.0, 1e5), nargs="+", default=[25.0, 50.0],
                   help="N s/m")  # fmt: skip
    p.add_argument("--travel", type=common.real(0.0, 0.2), nargs="+", default=[0.06],
                   help="strokes, m")  # fmt: skip
    p.add_argument("--no-rigid", action="store_true", help="leave out the rigid baseline")
    p.set_defaults(func=run_sweep)


def _mismatch_row(r: dict) -> str:
    """One point of the mismatch table."""
    low, high = r["ci95"]
    rate = "  n/a" if r["rate"] is None else f"{100 * r['rate']:5.1f}"
    paired = r["vs_matched"]
    versus = "(reference)" if r["matched"] else "n/a"
    if not r["matched"] and paired["difference"] is not None:
        d_low, d_high = paired["ci95"]
        versus = (f"{100 * paired['difference']:+5.1f} ({100 * d_low:+5.1f} to "
                  f"{100 * d_high:+5.1f})")  # fmt: skip
    errors = ", ".join(
        "n/a" if e["median"] is None else f"{1000 * e['median']:.0f}/{1000 * e['p90']:.0f}"
        for e in (r["prediction_error_at_catch"], r["prediction_error_at_catch_final"])
    )
    return (f"  {r['key']:26} {r['caught']:3d}/{r['n']:<3d}  {rate} ({100 * low:3.0f}-"
            f"{100 * high:3.0f})     {versus:30} {errors}")  # fmt: skip


def run_mismatch(args: argparse.Namespace) -> int:
    """The closed loop with the plant's drag and spin differing from the controller's prior:
    mismatch.json, mismatch.png."""
    from ballcatch.evaluation.mismatch import grid, run_mismatch

    cfg = inputs.load(args.config)
    out = inputs.out_dir("--out", args.out)
    try:
        points = grid(args.drag_scales, args.spin_rps, args.estimators)
    except ValueError as error:
        raise ConfigError("--drag-scales/--spin-rps/--estimators", str(error)) from None
    throws, run = _grid_run(args, cfg)
    summary = run_mismatch(out, cfg, run, throws=throws, points=points)
    print(f"mismatch campaign, {summary['n_throws']} {args.distribution} throws per point, "
          f"{summary['perception']} perception, seed {args.seed}:")  # fmt: skip
    print("  point                      caught   rate % (95 % CI)   vs matched, points (95 % CI)"
          "   error at contact, mm, median/p90: t_b, executed")  # fmt: skip
    for r in summary["points"]:
        print(_mismatch_row(r))
    print(f"  wrote {out / 'mismatch.json'} and {out / 'mismatch.png'}")
    return 0


def _mismatch_arguments(p: argparse.ArgumentParser) -> None:
    numbers = common.comma_list
    p.add_argument("--drag-scales", type=numbers(common.real(0.0, 10.0, open_low=True), "numbers"),
                   default=[0.5, 1.0, 2.0], metavar="S,S,...",
                   help="the plant's drag over the prior's (default 0.5,1,2)")  # fmt: skip
    p.add_argument("--spin-rps", type=numbers(common.real(0.0, 30.0), "numbers"), default=[0.0],
                   metavar="R,R,...", help="backspin rates, rev/s (default 0)")  # fmt: skip
    p.add_argument("--estimators", type=numbers(common.one_of(ESTIMATOR_NAMES), "estimators"),
                   default=["drag_ekf", "drag_ekf_k"], metavar="E,E,...",
                   help=f"of {', '.join(ESTIMATOR_NAMES)} (default: both drag EKFs)")  # fmt: skip
    p.set_defaults(func=run_mismatch)


def _grid_parents(per: str) -> tuple[argparse.ArgumentParser, ...]:
    """The flags of ``sweep`` and ``mismatch``: ``--n`` throws ``per`` point of the grid."""
    return (
        common.config_flag(),
        common.out_flag("output directory"),
        common.distribution_flag("throw distribution (name or file)"),
        common.n_flag(f"throws per {per}", default=40),
        common.perception_flag(),
        common.seed_flag(),
        common.run_flags(),
    )


ENVELOPE = Command(
    "envelope",
    None,
    "catchable share and catch rates per arrival speed",
    _envelope_arguments,
    parents=(
        common.config_flag(),
        common.out_flag("output directory"),
        common.perception_flag(),
        common.seed_flag(),
        common.run_flags(),
    ),
)
SWEEP = Command(
    "sweep",
    None,
    "catch rate over a grid of compliant-mount settings",
    _sweep_arguments,
    parents=_grid_parents("setting"),
)
MISMATCH = Command(
    "mismatch",
    None,
    "catch rate and prediction error with the plant's drag and spin off the prior",
    _mismatch_arguments,
    parents=_grid_parents("point"),
)
