"""The closed catching loop end to end: the default throws are caught, a throw out of reach is
declined with the robot left where it was, results are reproducible, bad throw files are
refused with the field named, and the judge's verdicts."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.cli import main
from ballcatch.config import ScenarioConfig, replace
from ballcatch.sim.episode import LOG_COLUMNS, run_episode
from ballcatch.sim.judge import judge
from ballcatch.sim.throws import DEFAULT_THROWS, Throw, ThrowError, throw_from_dict


@pytest.fixture(scope="module")
def cfg():
    return ScenarioConfig()


def test_the_paper_planner_catches_the_lob_directly_and_the_toss_indirectly(cfg, lut_table):
    paper = replace(cfg, planning=replace(cfg.planning, strategy_set="paper"))
    for name, strategy in (("lob", "direct"), ("toss", "indirect")):
        episode = run_episode(paper, DEFAULT_THROWS[name], seed=0, table=lut_table)
        r = episode.result
        assert (r.outcome, r.strategy) == ("caught", strategy), (name, r.details)
        assert r.planning["strategy_set"] == "paper"
        assert r.planning["strategies"] == ["direct", "indirect"]
        # the paper's slower planner has a longer budget: its first plan takes effect later
        assert r.planning["budget"] == 0.1
        t_decided = episode.catcher.decisions[0][0]
        assert episode.catcher.plans[0].t_plan == pytest.approx(t_decided + 0.1)
    assert r.t_b < r.t_r < r.t_c < r.t_d


@pytest.mark.slow
@pytest.mark.parametrize("name", ["lob", "throw"])
def test_the_default_throws_are_caught_with_rendered_images(cfg, lut_table, name):
    """MuJoCo-rendered stereo images (0.1-0.6 s per frame here: minutes per episode)."""
    episode = run_episode(cfg, DEFAULT_THROWS[name], seed=0, perception="rendered", table=lut_table)
    assert episode.result.outcome == "caught", episode.result.details
    assert episode.result.perception == "rendered"


@pytest.mark.slow
def test_the_default_throws_are_caught_when_moved_by_a_millimetre(
    lut_table, lut_cache, monkeypatch
):
    """Issue 25's robustness target: each default throw moved by up to 1 mm and 1 cm/s, seeds
    0-19, synthetic images: 60 of 60 caught, and no plan ends within the range margin
    (`benchmarks/range_margin.py` prints the same figures; about 3 min on 2 cores)."""
    from ballcatch.evaluation.perturbed import perturbed_defaults, run_perturbed_defaults

    monkeypatch.setenv("BALLCATCH_CACHE", str(lut_cache))  # the session's tables, for workers
    cfg = ScenarioConfig()
    records = list(
        run_perturbed_defaults(cfg, perturbed_defaults(20), "synthetic", workers=2, progress=False)
    )
    assert len(records) == 60
    results = [record["result"] for _, record in records]
    lost = [(t.name, t.seed, r["outcome"]) for (t, _), r in zip(records, results, strict=True)
            if r["outcome"] != "caught"]  # fmt: skip
    assert not lost
    margin = cfg.planning.range_margin
    assert all(r["range_clearance"] >= margin - 1e-9 for r in results)


def test_a_throw_far_out_of_reach_gives_no_catch_and_leaves_the_robot_where_it_was(
    cfg, lut_table, robot
):
    # in the cameras' view, but it flies 2.6 m high over the robot and lands far behind it
    far = Throw(np.array([0.5, 2.5, 1.2]), np.array([0.0, -4.5, 5.5]))
    episode = run_episode(cfg, far, seed=0, table=lut_table)
    assert episode.result.outcome == "no_catch" and episode.result.strategy == "none"
    assert episode.result.details["no_catch_reason"] == "planner declined"
    assert episode.result.t_b is not None  # it was seen and predicted
    col = {name: i for i, name in enumerate(LOG_COLUMNS)}
    q = episode.log[:, col["q1"] : col["q6"] + 1]
    assert np.abs(q - robot.ready).max() < 2e-3  # held at the ready pose all along
    assert episode.result.safety["torque_saturation_periods"] == 0


def test_the_same_seed_gives_the_same_episode(cfg, lut_table):
    runs = [run_episode(cfg, DEFAULT_THROWS["throw"], seed=3, table=lut_table) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].log, runs[1].log)
    from ballcatch.evaluation.campaign import MACHINE_FIELDS as machine  # wall-clock fields

    strip = [{k: v for k, v in run.result.to_dict().items() if k not in machine} for run in runs]
    assert strip[0] == strip[1]


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"velocity": [0, 0, 1]}, "throw.position: missing"),
        ({"position": [0, 0], "velocity": [0, 0, 1]}, "throw.position: expected three"),
        ({"position": [0, 0, 1], "velocity": [0, "a", 1]}, "throw.velocity: expected three"),
        ({"position": [0, 0, 1], "velocity": [0, float("nan"), 1]}, "throw.velocity"),
        ({"position": [0, 0, -1], "velocity": [0, 0, 1]}, "throw.position: z must be above"),
        ({"position": [0, 0, 1], "velocity": [0, 0, 1], "spin": 3}, "unknown field 'spin'"),
        ({"position": [0, 0, 1], "velocity": [0, 0, 1], "ball": 3}, "throw.ball: expected"),
        ([1, 2, 3], "expected a JSON object"),
    ],
)
def test_invalid_throws_are_refused_with_the_field_named(data, field):
    with pytest.raises(ThrowError, match=field.replace("(", r"\(")):
        throw_from_dict(data)


def test_the_catch_command_reports_a_bad_throw_file_and_a_bad_ball_override(
    tmp_path, capsys, lut_table, lut_cache, monkeypatch
):
    monkeypatch.setenv("BALLCATCH_CACHE", str(lut_cache))
    bad = tmp_path / "bad.json"
    bad.write_text('{"position": [0.5, 2, 1.2], "velocity": [0, -3]}')
    assert main(["catch", "--throw", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "velocity: expected three finite numbers" in capsys.readouterr().err
    broken = tmp_path / "broken.json"
    broken.write_text('{"position": [0.5, 2, 1.2],')
    assert main(["catch", "--throw", str(broken), "--out", str(tmp_path / "o")]) == 2
    assert "not valid JSON" in capsys.readouterr().err
    heavy = tmp_path / "heavy.json"
    heavy.write_text('{"position": [0.5, 2, 1.2], "velocity": [0, -3, 2], "ball": {"mass": -1}}')
    assert main(["catch", "--throw", str(heavy), "--out", str(tmp_path / "o")]) == 2
    assert "ball.mass" in capsys.readouterr().err


def _log(n: int = 3001, dt: float = 0.001) -> np.ndarray:
    """A log of a ball resting on a plate at rest, to be edited into the other cases."""
    col = {name: i for i, name in enumerate(LOG_COLUMNS)}
    log = np.zeros((n, len(LOG_COLUMNS)))
    log[:, col["t"]] = np.arange(n) * dt
    log[:, col["q1"] : col["q6"] + 1] = 0.1
    log[:, col["ball_on_plate"]] = 1.0
    return log, col


def test_the_judge_tells_the_outcomes_apart(robot):
    log, col = _log()
    limits = robot.joint_limits
    assert judge(log, limits, declined=False).name == "caught"
    assert judge(log, limits, declined=True).name == "no_catch"
    rolling = log.copy()
    rolling[-300:, col["relative_speed"]] = 0.08  # still rolling in the last 0.5 s
    assert judge(rolling, limits, declined=False).name == "dropped"
    fell = log.copy()
    fell[2000:, col["ball_gap"]] = -0.5  # below the plate: fell off
    fell[2000:, col["ball_on_plate"]] = 0.0
    assert judge(fell, limits, declined=False).name == "dropped"
    bounced = log.copy()
    bounced[:, col["ball_gap"]] = 0.3
    bounced[:, col["ball_on_plate"]] = 0.0
    bounced[500:510, col["ball_on_plate"]] = 1.0  # touched for 10 ms
    assert judge(bounced, limits, declined=False).name == "bounced_off"
    missed = bounced.copy()
    missed[:, col["ball_on_plate"]] = 0.0
    assert judge(missed, limits, declined=False).name == "missed"
    near_limit = log.copy()
    near_limit[:100, col["q3"]] = 2.48  # joint 3 within 2 % of its range from +142.5 deg
    near_limit[:50, col["saturated_joints"]] = 1.0
    safety = judge(near_limit, limits, declined=False).safety
    assert safety == {"torque_saturation_periods": 50, "joint_limit_approach_periods": 100}
