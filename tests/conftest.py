"""Shared fixtures."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from ballcatch.config import ScenarioConfig
from ballcatch.robot import Robot, load_robot


@pytest.fixture(scope="session")
def robot() -> Robot:
    return load_robot("rx90b")


@pytest.fixture
def cfg() -> ScenarioConfig:
    return ScenarioConfig()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def lut_cache(tmp_path_factory):
    """A private cache directory for the look-up tables of this test session."""
    return tmp_path_factory.mktemp("lut")


@pytest.fixture(scope="session")
def lut_table(robot, lut_cache):
    """The default scenario's w_j + w_d table, built once per session (about 20 s on 2 cores)."""
    from ballcatch.planning.lut import GridSpec, load_or_build

    grid = GridSpec.from_config(ScenarioConfig())
    return load_or_build(robot, grid, directory=lut_cache, progress=False)
