"""``ballcatch faults``: the fault campaign, N episodes per fault kind on the same throws."""

from __future__ import annotations

import argparse

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group

#: `ballcatch faults --kinds` (ballcatch.sim.faults.FAULT_KINDS; listed here so that the
#: parser does not import the simulation)
FAULT_KIND_NAMES = (
    "none", "occlusion", "frame_drops", "false_detections", "latency_spikes", "link_loss",
    "garbage_messages", "ft_noise", "calibration_error", "model_mismatch", "torque_limit",
)  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """The fault campaign: N episodes per fault kind on the same throws; faults.json."""
    from ballcatch.evaluation.fault_campaign import run_faults

    cfg = inputs.load(args.config)
    out = inputs.out_dir("--out", args.out)
    summary = run_faults(out, cfg, inputs.run_options(args), n=args.n, kinds=tuple(args.kinds))
    print(f"fault campaign, {args.n} episodes per kind, {summary['campaign']['perception']} "
          "perception:")  # fmt: skip
    print("  fault               caught  rate     crashes  safety violations  supervisor trips")
    for r in summary["rows"]:
        rate = "  n/a" if r["catch_rate"] is None else f"{100 * r['catch_rate']:5.1f} %"
        kinds = ", ".join(f"{k} {v}" for k, v in r["trips_by_kind"].items())
        print(f"  {r['fault']:18} {r['caught']:3d}/{r['n']:<3d} {rate}  {r['crashes']:7d}  "
              f"{r['safety_violations']:17d}  {r['safety_trips']:16d}"
              + (f" ({kinds})" if kinds else ""))  # fmt: skip
    print(f"  wrote {out / 'faults.json'} and {out / 'report.html'}")
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--kinds", nargs="+", choices=FAULT_KIND_NAMES,
                   default=list(FAULT_KIND_NAMES),
                   help="fault kinds (default: all; none is the fault-free baseline)")  # fmt: skip
    p.set_defaults(func=run)


COMMAND = Command(
    "faults",
    Group.EVALUATE,
    "a fault campaign: N episodes per fault kind (occlusion, frame drops, link loss, ...) on "
    "the same throws",
    add_arguments,
    parents=(
        common.config_flag(),
        common.n_flag("episodes per fault kind"),
        common.seed_flag("campaign seed (throws, faults)"),
        common.out_flag("campaign directory"),
        common.perception_flag(),
        common.run_flags(),
    ),
)
