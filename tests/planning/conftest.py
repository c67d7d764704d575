"""The planner's tests run for every arm: `robot` and `lut_table` are parametrised here over
the model folders (the session-wide fixtures of tests/conftest.py are the RX90B's)."""

from __future__ import annotations

import pytest

from ballcatch.robot import Robot, load_robot

ARMS = ("rx90b", "tx90")


@pytest.fixture(scope="session", params=ARMS)
def robot(request) -> Robot:
    return load_robot(request.param)


@pytest.fixture(scope="session")
def lut_table(robot, load_lut):
    """The default scenario's table for the arm, once per run (`load_lut`)."""
    return load_lut(robot)
