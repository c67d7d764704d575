"""The command line: every command runs and writes what it says."""

from __future__ import annotations

import json

import pytest

from ballcatch.cli import main


def test_render_writes_both_stereo_views(tmp_path, capsys):
    assert main(["render", "--out", str(tmp_path)]) == 0
    for name in ("stereo1.png", "stereo2.png", "stereo.png", "overview.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert "stereo1" in capsys.readouterr().out


def test_demo_catches_the_default_throws(tmp_path, capsys, lut_table, lut_cache, monkeypatch):
    """`make demo`, the main job: the default lob, toss and throw, each caught."""
    monkeypatch.setenv("BALLCATCH_CACHE", str(lut_cache))  # the session's table
    assert main(["demo", "--out", str(tmp_path)]) == 0
    for name in ("lob", "toss", "throw"):
        result = json.loads((tmp_path / name / "result.json").read_text())
        assert result["outcome"] == "caught", name
        assert result["strategy"] in ("moving", "direct"), name  # the default planner's
        assert (tmp_path / name / "trajectory.png").exists()
        assert (tmp_path / name / "log.csv").exists()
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
    tmp_path, capsys, lut_cache, monkeypatch
):
    """`[robot] name = "tx90"` picks the other model folder end to end (its own table)."""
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
