"""``ballcatch track``: the 3D ball track of two videos, optionally streamed to a controller."""

from __future__ import annotations

import argparse
import sys

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group


class _TrackStream:
    """``track --send``: stream each frame's result; a failed link stops the sending, never the
    track (its CSV is written all the same)."""

    def __init__(self, sender) -> None:
        self.sender = sender
        self.error: str | None = None

    def connect(self) -> None:
        try:
            self.sender.connect(timeout=5.0)
        except OSError as error:
            self.fail(error)

    def fail(self, error: BaseException) -> None:
        sent = self.sender.messages_sent
        self.error = f"{str(error) or type(error).__name__} (after {sent} messages)"
        self.sender.close()

    def __call__(self, result) -> None:  # a measurement, or a heartbeat so the link stays alive
        from ballcatch.perception.measurement import BallMeasurement

        if self.error is not None:
            return
        try:
            if isinstance(result, BallMeasurement):
                self.sender.send(result)
            else:
                self.sender.send_heartbeat()
        except OSError as error:
            self.fail(error)


def run(args: argparse.Namespace) -> int:
    """Track the ball in two videos and write the 3D track as CSV."""
    from ballcatch.perception.calibration import CalibrationError, load_stereo_calibration
    from ballcatch.perception.link import MeasurementSender
    from ballcatch.perception.video import VideoError, track_videos, write_track_csv

    cfg = inputs.load(args.config)
    inputs.out_file("--out", args.out)
    stream = None
    try:
        rig = load_stereo_calibration(args.calib)
        if args.send:
            host, _, port = args.send.rpartition(":")
            sender = MeasurementSender(host or cfg.perception.link_host, int(port), args.token)
            stream = _TrackStream(sender)
            stream.connect()
        result = track_videos(
            args.left,
            args.right,
            rig,
            cfg.perception,
            cfg.ball.radius,
            stream,
            calibration=args.calib,
        )
    except (CalibrationError, VideoError, OSError, ValueError) as error:
        print(f"ballcatch: error: {common.error_line(error)}", file=sys.stderr)
        return 2
    finally:
        if stream is not None:
            stream.sender.close()
    write_track_csv(result.measurements, args.out)
    frame = "world" if rig.registered else "camera 1"
    print(
        f"{result.frames} frame pairs at {result.fps:g} Hz: {len(result.measurements)} ball "
        f"positions ({frame} frame) written to {args.out}"
    )
    rejected = {k: v for k, v in result.stats.items() if k.startswith("rejected")}
    if rejected:
        print(
            "  no measurement: " + ", ".join(f"{k[9:]} x{v}" for k, v in sorted(rejected.items()))
        )
    if stream is not None and stream.error is not None:
        print(
            f"ballcatch track: warning: the link to {args.send} failed: {stream.error}; "
            f"the track was written to {args.out} all the same",
            file=sys.stderr,
        )
        return 1
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--left", required=True, help="video of camera 1")
    p.add_argument("--right", required=True, help="video of camera 2")
    p.add_argument("--calib", required=True, help="OpenCV stereo calibration YAML (M1, D1, ...)")
    p.add_argument(
        "--send",
        type=common.host_port,
        metavar="HOST:PORT",
        help="also stream each measurement over TCP to a controller (docs/link-protocol.md); "
        "a failed link stops the streaming, not the track (exit status 1)",
    )
    p.add_argument(
        "--token",
        help="the link's shared token (default: $BALLCATCH_LINK_TOKEN, else the built-in "
        "local one)",
    )
    p.set_defaults(func=run)


COMMAND = Command(
    "track",
    Group.PERCEIVE,
    "the 3D ball track of two synchronised videos as CSV, optionally streamed to a controller "
    "over TCP",
    add_arguments,
    parents=(common.config_flag(), common.out_flag("output CSV (t,x,y,z,quality)")),
)
