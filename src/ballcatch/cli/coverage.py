"""``ballcatch coverage``: where both stereo cameras see the whole ball."""

from __future__ import annotations

import argparse

import numpy as np

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group


def run(args: argparse.Namespace) -> int:
    """Where both stereo cameras see the whole ball."""
    from ballcatch.perception.camera import stereo_coverage, stereo_rig

    cfg = inputs.load(args.config)
    rig = stereo_rig(cfg.cameras)
    for camera in rig:
        print(
            f"{camera.name}: at {camera.p_world_cam.round(3).tolist()} m, "
            f"field of view {camera.fovx_deg:.1f} x {camera.fovy_deg:.1f} deg"
        )
    print("x [m]  y [m]  z range seen by both cameras [m]")
    for x, y, z_min, z_max in stereo_coverage(
        rig, cfg.ball.radius, [0.2, 0.5, 0.8], np.arange(-0.5, 3.01, 0.25), np.linspace(0, 3, 601)
    ):
        seen = "not seen" if z_min is None else f"{z_min:.2f} - {z_max:.2f}"
        print(f"{x:5.2f}  {y:5.2f}  {seen}")
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.set_defaults(func=run)


COMMAND = Command(
    "coverage",
    Group.PERCEIVE,
    "where both stereo cameras see the whole ball: a table of heights per floor position",
    add_arguments,
    parents=(common.config_flag(),),
)
