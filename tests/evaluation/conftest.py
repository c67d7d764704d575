"""Fixtures of the evaluation tests."""

from __future__ import annotations

import pytest

from ballcatch.config import ScenarioConfig, replace


@pytest.fixture(scope="module")
def brief_cfg():
    """0.6 s episodes: the throw seen, planned and the arm moving, the ball not yet met (a
    miss, or no catch): for the bookkeeping of campaigns, whose records are what they test."""
    cfg = ScenarioConfig()
    catching = replace(cfg.catching, duration=0.6, max_duration=0.6)
    return replace(cfg, catching=catching)


@pytest.fixture(scope="module")
def short_cfg():
    """1.5 s episodes (up to 2 s while the ball settles): plan, catch or drop, cheaply (a test
    module may define its own)."""
    cfg = ScenarioConfig()
    catching = replace(cfg.catching, duration=1.5, max_duration=2.0)
    return replace(cfg, catching=catching)
