"""The planner's tests run for every arm: `robot` and `lut_table` are parametrised here over
the model folders (the session-wide fixtures of tests/conftest.py are the RX90B's)."""

from __future__ import annotations

import pytest

from ballcatch.config import ScenarioConfig
from ballcatch.robot import Robot, load_robot

ARMS = ("rx90b", "tx90")


@pytest.fixture(scope="session", params=ARMS)
def robot(request) -> Robot:
    return load_robot(request.param)


@pytest.fixture(scope="session")
def lut_table(robot, lut_cache):
    """The default scenario's table for the arm (about 20 s to build on 2 cores, per arm)."""
    from ballcatch.planning.lut import GridSpec, load_or_build

    grid = GridSpec.from_config(ScenarioConfig())
    return load_or_build(robot, grid, directory=lut_cache, progress=False)
