"""The registry: every ``ballcatch`` command, in the order of the top-level help.

A new command is a module with a `ballcatch.cli.command.Command` called ``COMMAND`` and one
line here.
"""

from __future__ import annotations

from ballcatch.cli import (
    calibrate_ball,
    campaign,
    catch,
    coverage,
    demo,
    drop,
    experiment,
    faults,
    impact,
    lut,
    make_videos,
    oracle,
    plot,
    render,
    throws,
    track,
)
from ballcatch.cli.command import Command

COMMANDS: tuple[Command, ...] = (
    demo.COMMAND,
    catch.COMMAND,
    campaign.COMMAND,
    faults.COMMAND,
    oracle.COMMAND,
    experiment.COMMAND,
    render.COMMAND,
    track.COMMAND,
    make_videos.COMMAND,
    coverage.COMMAND,
    calibrate_ball.COMMAND,
    throws.COMMAND,
    lut.COMMAND,
    plot.COMMAND,
    drop.COMMAND,
    impact.COMMAND,
)
