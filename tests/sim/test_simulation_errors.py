"""The plant watches itself: an episode whose physics MuJoCo could not keep (it reset an
unstable state) ends as ``sim_error``, never as a ``no_catch``, and campaigns count it apart."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.config import ScenarioConfig, replace
from ballcatch.evaluation.summary import summarize
from ballcatch.sim.episode import run_episode
from ballcatch.sim.throws import Throw


@pytest.fixture(scope="module")
def short():
    cfg = ScenarioConfig()
    return replace(cfg, catching=replace(cfg.catching, duration=0.6, max_duration=0.7))


@pytest.mark.parametrize("case", ["a throw at 1e6 m/s", "gravity 1e12"])
def test_an_unstable_simulation_is_a_sim_error(short, case, lut_table):
    throw = Throw(np.array([0.5, 2.5, 1.2]), np.array([0.0, -3.0, 2.0]))
    cfg = short
    if case == "a throw at 1e6 m/s":
        throw = Throw(throw.position, np.array([0.0, -1e6, 0.0]))
    else:  # the scenario refuses it (world.gravity <= 50); the plant's guard behind that check
        world = replace(short.world)
        object.__setattr__(world, "gravity", 1e12)  # past the validation, as a bug would be
        cfg = replace(short, world=world)
    episode = run_episode(cfg, throw, seed=0, perception="projected", table=lut_table)
    assert episode.result.outcome == "sim_error"
    assert episode.result.details["simulation_warnings"]["mjWARN_BADQACC"] >= 1


def test_a_sound_episode_has_no_simulation_warnings(short, lut_table):
    throw = Throw(np.array([0.5, 2.5, 1.2]), np.array([0.0, -3.0, 2.0]))
    episode = run_episode(short, throw, seed=0, perception="projected", table=lut_table)
    assert episode.result.outcome != "sim_error"
    assert "simulation_warnings" not in episode.result.details


def test_sim_errors_are_counted_apart_from_the_catch_rate():
    def record(i, outcome):
        result = {"outcome": outcome, "strategy": "moving" if outcome == "caught" else "none",
                  "details": {}}  # fmt: skip
        return {"index": i, "throw": {}, "result": result}

    records = [record(0, "caught"), record(1, "no_catch"), record(2, "sim_error"),
               record(3, "sim_error")]  # fmt: skip
    summary = summarize(records)
    assert summary["n"] == 2 and summary["caught"] == 1 and summary["catch_rate"] == 0.5
    assert summary["sim_errors"] == 2 and summary["outcomes"]["sim_error"] == 2
    assert "sim error" not in summary["failure_reasons"]
