"""``ballcatch make-videos``: synthetic stereo footage of a throw, to try ``track`` on."""

from __future__ import annotations

import argparse

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group


def run(args: argparse.Namespace) -> int:
    """Synthetic stereo footage of a throw, for trying `ballcatch track`."""
    from ballcatch.sim.videos import write_flight_videos

    cfg = inputs.load(args.config)
    inputs.out_dir("--out", args.out)
    videos = write_flight_videos(cfg, args.out, source=args.source, seed=cfg.seed)
    print(f"{videos.frames} frames per camera at {cfg.cameras.rate_hz:g} Hz")
    for path in (videos.left, videos.right, videos.calibration, videos.truth):
        print(f"  wrote {path}")
    print(
        f"try: ballcatch track --left {videos.left} --right {videos.right} "
        f"--calib {videos.calibration} --out track.csv"
    )
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--source", choices=["synthetic", "rendered"], default="synthetic")
    p.set_defaults(func=run)


COMMAND = Command(
    "make-videos",
    Group.PERCEIVE,
    "synthetic stereo videos of a throw with their calibration and true track, to try track on",
    add_arguments,
    parents=(common.config_flag(), common.out_flag("output directory")),
)
