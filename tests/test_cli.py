"""The command line: every command runs and writes what it says."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ballcatch.cli import main


def test_render_writes_both_stereo_views(tmp_path, capsys):
    assert main(["render", "--out", str(tmp_path)]) == 0
    for name in ("stereo1.png", "stereo2.png", "stereo.png", "overview.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert "stereo1" in capsys.readouterr().out


def test_demo_catches_the_default_throws(tmp_path, capsys, lut_table, lut_cache, monkeypatch):
    """`make demo`, the main job: the default lob, toss and throw, with synthetic stereo images
    and the colour tracker in the loop, seed 0, each caught (robustly: 60 of 60 when moved by
    up to 1 mm and 1 cm/s, tests/sim/test_episode.py's slow test), with what `ballcatch catch`
    writes for each: result.json's fields, log.csv, trajectory.png."""
    from ballcatch.sim.episode import LOG_COLUMNS

    monkeypatch.setenv("BALLCATCH_CACHE", str(lut_cache))  # the session's table
    assert main(["demo", "--out", str(tmp_path)]) == 0
    keys = {
        "outcome", "strategy", "contacts", "t_a", "t_b", "t_r", "t_c", "t_d", "range_clearance",
        "prediction_error_at_catch", "prediction_error_at_catch_final", "plan_latency_ms",
        "plan_latencies_ms", "late_plans", "retries", "safety", "seed", "planning",
    }  # fmt: skip
    for name in ("lob", "toss", "throw"):
        r = json.loads((tmp_path / name / "result.json").read_text())
        assert keys <= set(r), name
        assert r["outcome"] == "caught", (name, r["details"])
        assert r["perception"] == "synthetic" and r["seed"] == 0
        assert r["strategy"] in ("moving", "direct"), name  # the default planner's
        assert 0.0 <= r["prediction_error_at_catch_final"] < 0.1  # m: the executed plan's
        kinds = [c["kind"] for c in r["contacts"]]
        assert kinds[-1] == "catch" and set(kinds[:-1]) <= {"rebound"}
        assert 0.0 <= r["t_a"] < r["t_b"] < r["t_c"] < r["t_d"] < 3.0
        assert r["t_c"] == r["contacts"][-1]["t"] and (r["t_r"] is None) == (len(kinds) == 1)
        assert r["range_clearance"] >= r["planning"]["range_margin"] - 1e-9
        assert r["details"]["final_relative_speed"] < 0.05  # at rest on the plate
        if r["strategy"] == "moving":
            assert kinds == ["rebound", "catch"]
            rebound = r["contacts"][0]
            assert r["t_b"] < rebound["t"] < rebound["t_out"] < r["t_c"] < r["t_d"]
            # the plate met the ball moving with it, at a fraction of its speed
            speed_in, plate = np.linalg.norm(rebound["v_ball"]), np.linalg.norm(rebound["v_plate"])
            assert 0.05 * speed_in < plate < 0.6 * speed_in
            # the ball touched the plate first near the planned rebound
            assert abs(r["details"]["first_plate_contact"] - rebound["t"]) < 0.02
        header = (tmp_path / name / "log.csv").read_text().splitlines()[0].split(",")
        assert header == list(LOG_COLUMNS)
        assert (tmp_path / name / "trajectory.png").stat().st_size > 10_000
    # 5.4 m/s is beyond a matched catch on this arm: the throw needs the moving first contact
    assert json.loads((tmp_path / "throw" / "result.json").read_text())["strategy"] == "moving"
    out = capsys.readouterr().out
    assert out.count("caught") == 3


def test_coverage_prints_a_table(capsys):
    assert main(["coverage"]) == 0
    out = capsys.readouterr().out
    assert "field of view" in out and "not seen" in out  # some far corners are out of view


def test_drop_test_command(capsys):
    assert main(["drop-test", "--speeds", "3"]) == 0
    out = capsys.readouterr().out
    assert "plate" in out and "floor" in out


def test_bad_config_file_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[ball]\nradius = -1.0\n")
    assert main(["coverage", "--config", str(bad)]) == 2
    assert "ball.radius" in capsys.readouterr().err


def test_unknown_command_is_one_line_and_exit_2(capsys):
    assert main(["fly"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("ballcatch: error: argument command: invalid")


def test_the_second_arm_catches_the_toss_from_its_scenario(
    tmp_path, capsys, lut_cache, load_lut, monkeypatch
):
    """`[robot] name = "tx90"` picks the other model folder end to end (its own table)."""
    from ballcatch.config import scenario_for
    from ballcatch.robot import load_robot

    load_lut(load_robot("tx90"), scenario_for("tx90"))  # the run's table, built once
    monkeypatch.setenv("BALLCATCH_CACHE", str(lut_cache))
    config = tmp_path / "tx90.toml"
    config.write_text('[robot]\nname = "tx90"\n')
    out = tmp_path / "catch"
    args = ["catch", "--config", str(config), "--default", "toss", "--perception", "ideal"]
    assert main([*args, "--out", str(out)]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["outcome"] == "caught"
    assert "caught" in capsys.readouterr().out


def test_the_numerical_solver_can_be_chosen_in_the_scenario():
    from ballcatch.config import config_from_dict
    from ballcatch.robot import robot_from_config

    cfg = config_from_dict({"robot": {"name": "rx90b", "kinematics": "numerical"}})
    robot = robot_from_config(cfg.robot)
    assert robot.kinematics.name == "numerical"
    p, R = robot.fk(robot.ready)
    assert any(abs(q - robot.ready).max() < 1e-6 for q in robot.ik(p, R))
    with pytest.raises(Exception, match=r"robot\.kinematics"):
        config_from_dict({"robot": {"kinematics": "magic"}})
