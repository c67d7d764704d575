"""The command line: every command runs and writes what it says."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ballcatch.cli import build_parser, main
from ballcatch.cli.command import subcommands


def test_render_writes_both_stereo_views(tmp_path, capsys):
    assert main(["render", "--out", str(tmp_path)]) == 0
    for name in ("stereo1.png", "stereo2.png", "stereo.png", "overview.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert "stereo1" in capsys.readouterr().out


def test_demo_catches_the_default_throws(tmp_path, capsys, lut_table, lut_cache, monkeypatch):
    """`make demo`, the main job: the default lob, toss and throw, with synthetic stereo images
    and the colour tracker in the loop (``--perception synthetic``), seed 0, each caught
    (robustly: 60 of 60 when moved by up to 1 mm and 1 cm/s, tests/sim/test_episode.py's slow
    test), with what `ballcatch catch` writes for each: result.json's fields, log.csv,
    trajectory.png."""
    from ballcatch.sim.episode import LOG_COLUMNS

    monkeypatch.setenv("BALLCATCH_CACHE", str(lut_cache))  # the session's table
    assert main(["demo", "--perception", "synthetic", "--out", str(tmp_path)]) == 0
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
    args = ["catch", "--config", str(config), "--default", "toss", "--perception", "projected"]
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


def test_version_prints_the_package_version(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"ballcatch {version('ballcatch')}"


def _leaves(parser, name: str = "ballcatch"):
    """Every runnable command's parser, with its full name (``experiment sweep``, ...)."""
    children = subcommands(parser)
    if not children:
        yield name, parser
    for child, sub in children.items():
        yield from _leaves(sub, f"{name} {child}")


def test_the_top_level_help_says_what_ballcatch_is_and_groups_the_commands():
    from ballcatch.cli.command import Group
    from ballcatch.cli.commands import COMMANDS

    text = build_parser().format_help()
    assert "The ``ballcatch`` command." not in text
    assert "catches a thrown ball" in text
    headings = [text.index(f"{group.value}:") for group in Group]
    assert headings == sorted(headings)  # run, evaluate, perceive, tools
    for command in COMMANDS:  # each under its own heading, with its sentence
        at = text.index(f"\n  {command.name} ")
        group = list(Group).index(command.group)
        assert headings[group] < at, command.name
        assert group + 1 == len(headings) or at < headings[group + 1], command.name
        assert command.summary.split()[0] in text[at : at + 200]
    assert set(subcommands(build_parser())) == {c.name for c in COMMANDS}
    groups = {c.name: c.group.name for c in COMMANDS}
    assert [n for n, g in groups.items() if g == "RUN"] == ["demo", "catch", "replay", "campaign"]


def test_every_command_module_is_registered():
    """A command is a module with a COMMAND and a line in the registry: none is forgotten."""
    import importlib
    import pkgutil

    import ballcatch.cli
    from ballcatch.cli.command import Command
    from ballcatch.cli.commands import COMMANDS

    found = set()
    for module in pkgutil.iter_modules(ballcatch.cli.__path__):
        if module.name == "__main__":  # runs the command line
            continue
        command = getattr(importlib.import_module(f"ballcatch.cli.{module.name}"), "COMMAND", None)
        if isinstance(command, Command):
            found.add(command.name)
    assert found == {c.name for c in COMMANDS}


def test_every_perception_flag_has_the_same_default_and_says_it():
    """One default everywhere: the scenario's [perception] source, in every command's help."""
    seen = []
    for name, parser in _leaves(build_parser()):
        flags = [a for a in parser._actions if "--perception" in a.option_strings]
        if not flags:
            continue
        (flag,) = flags
        seen.append(name)
        assert flag.default is None, name  # None: the scenario's source
        assert "default: the scenario's [perception] source" in " ".join(
            parser.format_help().split()
        ), name
    assert {"ballcatch demo", "ballcatch catch", "ballcatch campaign", "ballcatch faults"} <= set(
        seen
    )
    assert {"ballcatch experiment envelope", "ballcatch experiment sweep"} <= set(seen)


def test_the_demo_runs_the_scenarios_perception_by_default(tmp_path, monkeypatch):
    """`demo` without ``--perception`` runs what `catch` and `campaign` run: the scenario's."""
    import ballcatch.cli.demo as demo
    from ballcatch.config import ScenarioConfig

    sources = []
    monkeypatch.setattr(
        demo, "run_catch", lambda cfg, throw, out, seed, perception, *a: sources.append(perception)
    )
    monkeypatch.setattr(demo, "catch_summary", lambda *a: "")
    config = tmp_path / "s.toml"
    config.write_text('[perception]\nsource = "synthetic"\n')
    assert main(["demo", "--out", str(tmp_path / "a")]) == 0
    assert main(["demo", "--config", str(config), "--out", str(tmp_path / "b")]) == 0
    assert sources == [ScenarioConfig().perception.source] * 3 + ["synthetic"] * 3


def test_the_cli_modules_are_small():
    """No module of the package over 300 lines, no function over 120."""
    import ast
    from pathlib import Path

    import ballcatch.cli

    for path in Path(ballcatch.cli.__file__).parent.glob("*.py"):
        text = path.read_text()
        assert len(text.splitlines()) <= 300, path.name
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                assert node.end_lineno - node.lineno < 120, (path.name, node.name)


def test_python_dash_m_runs_the_command_line():
    import os
    import subprocess
    import sys
    from pathlib import Path

    src = str(Path(__import__("ballcatch").__file__).parents[1])
    env = {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", "")}
    done = subprocess.run(
        [sys.executable, "-m", "ballcatch.cli", "--version"],
        capture_output=True, text=True, env=env, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 0 and done.stdout.startswith("ballcatch ")


def test_a_former_perception_name_runs_the_same_source():
    """``ideal``, the projected source's former name, is still accepted."""
    from ballcatch.config import ScenarioConfig
    from ballcatch.sim.imaging import ProjectedSource, make_source
    from ballcatch.sim.world import World

    cfg = ScenarioConfig()
    world = World(cfg, np.random.default_rng(0))
    for name in ("ideal", "projected"):
        source = make_source(name, cfg, world, np.random.default_rng(0))
        assert isinstance(source, ProjectedSource) and source.name == "projected"
    args = build_parser().parse_args(["catch", "--default", "toss", "--perception", "ideal",
                                      "--out", "x"])  # fmt: skip
    assert args.perception == "projected"  # read as its new name, so records say projected


def test_the_command_line_reference_in_docs_is_current():
    """docs/cli.md is what the parser prints (regenerate: python -m ballcatch.cli.reference >
    docs/cli.md); compared word by word, so a terminal's wrapping does not matter."""
    from ballcatch.cli.reference import reference

    written = (Path(__file__).parents[1] / "docs" / "cli.md").read_text()
    assert written.split() == reference().split(), "docs/cli.md is stale: regenerate it"
