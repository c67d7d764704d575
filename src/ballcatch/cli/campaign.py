"""``ballcatch campaign``: many seeded episodes; results.jsonl, summary.json, report.html."""

from __future__ import annotations

import argparse

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group
from ballcatch.config import ConfigError


def _print_summary(summary: dict) -> None:
    """The campaign's counts: caught, planning times, kept balls, settling, strategies."""
    low, high = summary["catch_rate_ci95"]
    rate = summary["catch_rate"]
    print(
        f"ballcatch campaign: {summary['caught']} of {summary['n']} caught"
        + ("" if rate is None else f" ({rate:.1%}, 95 % CI {low:.1%}-{high:.1%})")
        + (f", {summary['errors']} errors" if summary["errors"] else "")
    )
    latency = summary.get("plan_latency_ms")
    if latency:
        print(
            f"  planning: {latency['n']} calls, median {latency['median']:.1f} ms, p95 "
            f"{latency['p95']:.1f} ms, max {latency['max']:.1f} ms; "
            f"{summary['late_plans']} later than the budget"
        )
    met = summary.get("met")
    if met:
        low, high = summary["caught_of_met_ci95"]
        print(
            f"  after the contact: {summary['caught']} of the {met} balls the plate met kept "
            f"({summary['caught_of_met']:.1%}, 95 % CI {low:.1%}-{high:.1%}); bounces in "
            f"{summary.get('episodes_with_bounces', 0)} episodes, "
            f"{summary.get('recatches', 0)} re-catches"
        )
    settle = summary.get("settle_time_s")
    if settle and settle["n"]:
        print(
            f"  settling: {settle['n']} caught balls settled, median {settle['median']:.2f} s, "
            f"p95 {settle['p95']:.2f} s, max {settle['max']:.2f} s after the contact; "
            f"{settle['caught_unsettled']} caught never settled"
        )
    for name, group in summary["by_strategy"].items():
        if group["n"]:
            print(f"  {name:9} {group['caught']} of {group['n']} caught")
    for reason, count in list(summary["failure_reasons"].items())[:6]:
        print(f"  {count:5} x {reason}")


def run(args: argparse.Namespace) -> int:
    """Many seeded episodes on a process pool or Ray; results.jsonl and summary.json."""
    from ballcatch.evaluation.campaign import run_campaign

    cfg = inputs.load(args.config)
    out = inputs.out_dir("--out", args.out)
    throws, source = inputs.throws_from_args(args, cfg)
    envelope = None
    if args.envelope:
        envelope = inputs.read_json_input(args.envelope)
        if not isinstance(envelope, dict) or not isinstance(envelope.get("bins"), list):
            raise ConfigError("--envelope", f"{args.envelope}: not an envelope.json (no bins)")
    run = inputs.run_options(args, source)
    summary = run_campaign(out, cfg, run, throws=throws, envelope=envelope)
    _print_summary(summary)
    print(f"  wrote {out / 'results.jsonl'}, {out / 'summary.json'}, {out / 'report.html'}")
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--envelope", help="an envelope.json to show in the report beside the campaign")
    p.set_defaults(func=run)


COMMAND = Command(
    "campaign",
    Group.RUN,
    "a Monte Carlo campaign: many seeded episodes of a throw file or distribution, on a "
    "process pool or Ray, with a summary and an HTML report",
    add_arguments,
    parents=(
        common.config_flag(),
        common.throws_or_n_flags(),
        common.seed_flag("campaign seed (throws and episodes)"),
        common.out_flag("campaign directory"),
        common.perception_flag(),
        common.run_flags(),
    ),
)
