"""Tests for ballcatch.config: defaults, TOML round trip, validation messages."""

from __future__ import annotations

import math
import pickle
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from ballcatch.config import (
    STRATEGY_SETTINGS,
    BallConfig,
    CameraConfig,
    CatchRegionConfig,
    ConfigError,
    ControllerConfig,
    EstimationConfig,
    PerceptionConfig,
    RobotConfig,
    ScenarioConfig,
    WorldConfig,
    config_from_dict,
    config_to_dict,
    field_limits,
    load_config,
    replace,
    save_config,
)

SECTIONS = [
    RobotConfig,
    BallConfig,
    WorldConfig,
    CameraConfig,
    PerceptionConfig,
    EstimationConfig,
    ControllerConfig,
    CatchRegionConfig,
]


def test_defaults_are_valid_and_match_contract() -> None:
    cfg = ScenarioConfig()
    assert cfg.robot.name == "rx90b"
    assert cfg.ball.radius == 0.119
    assert cfg.ball.mass == 0.62
    assert cfg.ball.hollow
    assert cfg.ball.restitution_plate == 0.8
    assert cfg.world.timestep == 0.0005  # 2 kHz: resolves the 12 ms impact with 24 steps
    assert cfg.ball.contact_time == 0.012
    assert cfg.world.gravity == 9.81
    assert (cfg.cameras.width, cfg.cameras.height) == (1280, 1024)
    assert cfg.cameras.fixation_point == (0.5, 0.5, 0.8)
    assert cfg.controller.natural_frequency == 60.0
    assert cfg.controller.feedforward
    assert cfg.seed == 0
    # An empty mapping means "all defaults".
    assert config_from_dict({}) == cfg


def test_configs_are_frozen_and_hashable() -> None:
    cfg = ScenarioConfig()
    with pytest.raises(ValidationError, match="frozen"):
        cfg.ball.radius = 0.2  # type: ignore[misc]
    assert hash(cfg) == hash(ScenarioConfig())


def test_toml_round_trip(tmp_path: Path) -> None:
    cfg = ScenarioConfig(
        ball=BallConfig(radius=0.1, hollow=False, restitution_plate=0.5),
        cameras=CameraConfig(fixation_point=(1.0, -2.0, 0.25), width=640),
        world=WorldConfig(drag=False),
        seed=42,
    )
    path = tmp_path / "scenario.toml"
    save_config(cfg, path)
    assert load_config(path) == cfg
    assert load_config(str(path)) == cfg


def test_default_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "default.toml"
    save_config(ScenarioConfig(), path)
    data = tomllib.loads(path.read_text())
    assert set(data) == {
        "robot",
        "ball",
        "world",
        "cameras",
        "perception",
        "estimation",
        "controller",
        "catching",
        "planning",
        "catch_region",
        "safety",
        "seed",
    }
    assert load_config(path) == ScenarioConfig()


def test_config_to_dict_uses_lists_for_tuples() -> None:
    d = config_to_dict(ScenarioConfig())
    assert d["cameras"]["fixation_point"] == [0.5, 0.5, 0.8]
    assert d["ball"]["radius"] == 0.119
    assert config_from_dict(d) == ScenarioConfig()


def test_partial_file_overrides_one_value(tmp_path: Path) -> None:
    path = tmp_path / "partial.toml"
    path.write_text("[ball]\nradius = 0.12\n")
    cfg = load_config(path)
    assert cfg.ball.radius == 0.12
    assert cfg.ball == replace(BallConfig(), radius=0.12)
    assert cfg.robot == RobotConfig()
    assert cfg.cameras == CameraConfig()
    assert cfg.seed == 0


def test_int_accepted_for_float_and_converted() -> None:
    cfg = config_from_dict({"world": {"gravity": 10}, "cameras": {"fixation_point": [0, 1, 2]}})
    assert cfg.world.gravity == 10.0
    assert type(cfg.world.gravity) is float
    assert cfg.cameras.fixation_point == (0.0, 1.0, 2.0)
    assert all(type(x) is float for x in cfg.cameras.fixation_point)


def test_integral_float_accepted_for_int() -> None:
    cfg = config_from_dict({"seed": 7.0, "cameras": {"width": 640.0}})
    assert cfg.seed == 7
    assert type(cfg.seed) is int
    assert cfg.cameras.width == 640
    assert type(cfg.cameras.width) is int


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        ({"ball": {"radius": -0.1}}, "ball.radius: must be > 0, got -0.1"),
        ({"ball": {"mass": math.nan}}, "ball.mass: must be finite, got nan"),
        ({"ball": {"mass": math.inf}}, "ball.mass: must be finite, got inf"),
        ({"world": {"timestep": "fast"}}, "world.timestep: expected a number, got str 'fast'"),
        ({"world": {"timestep": 0}}, "world.timestep: must be in [1e-05, 0.01], got 0"),
        ({"world": {"timestep": 0.02}}, "world.timestep: must be in [1e-05, 0.01], got 0.02"),
        ({"ball": {"raduis": 0.1}}, "ball.raduis: unknown key (known: radius, mass, hollow"),
        ({"unknown_section": {}}, "unknown_section: unknown section (known: robot, ball"),
        ({"robot": {"unknown_section": {}}}, "robot.unknown_section: unknown key"),
        (
            {"cameras": {"fixation_point": [0.5, 0.5]}},
            "cameras.fixation_point: expected 3 numbers, got 2",
        ),
        (
            {"cameras": {"fixation_point": [0.5, "x", 0.8]}},
            "cameras.fixation_point[1]: expected a number",
        ),
        ({"cameras": {"fixation_point": 0.5}}, "cameras.fixation_point: expected 3 numbers"),
        ({"ball": {"radius": True}}, "ball.radius: expected a number, got bool True"),
        ({"ball": {"restitution_plate": 1.0}}, "ball.restitution_plate: must be in (0, 1), got 1"),
        ({"ball": {"restitution_floor": 0}}, "ball.restitution_floor: must be in (0, 1), got 0"),
        ({"ball": {"hollow": 1}}, "ball.hollow: expected true or false, got int 1"),
        ({"robot": {"mass_mismatch": 1.0}}, "robot.mass_mismatch: must be in [0, 1), got 1"),
        ({"robot": {"encoder_position_noise": -1e-3}}, "robot.encoder_position_noise: must be >="),
        ({"robot": {"name": 3}}, "robot.name: expected a string"),
        ({"cameras": {"width": 640.5}}, "cameras.width: expected an integer, got float 640.5"),
        ({"cameras": {"height": 0}}, "cameras.height: must be > 0, got 0"),
        ({"seed": -1}, "seed: must be in [0, 9223372036854775807], got -1"),
        ({"seed": True}, "seed: expected an integer, got bool True"),
        ({"ball": 3}, "ball: expected a table, got int 3"),
        ({"controller": {"damping_ratio": 0.0}}, "controller.damping_ratio: must be > 0"),
    ],
)
def test_bad_values_raise_config_error_with_field_path(data: dict, expected: str) -> None:
    with pytest.raises(ConfigError) as info:
        config_from_dict(data)
    assert expected in str(info.value)
    assert isinstance(info.value, ValueError)
    assert str(info.value).startswith(info.value.field_path)


def test_error_in_file_names_file_and_field(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[ball]\nradius = -0.1\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: ball\.radius: must be > 0") as info:
        load_config(path)
    assert info.value.field_path == "ball.radius"
    assert info.value.file == str(path)


def test_corrupt_toml_raises_config_error_naming_file(tmp_path: Path) -> None:
    path = tmp_path / "corrupt.toml"
    path.write_text("[ball\nradius = = 1\n")
    with pytest.raises(ConfigError, match=r"corrupt\.toml: invalid TOML: .+") as info:
        load_config(path)
    assert isinstance(info.value.__cause__, tomllib.TOMLDecodeError)


def test_missing_file_raises_file_not_found(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        load_config(tmp_path / "nope.toml")


def test_direct_construction_validates_with_section_prefix() -> None:
    with pytest.raises(ConfigError, match=r"^ball\.radius: must be > 0, got -1$"):
        BallConfig(radius=-1)
    with pytest.raises(ConfigError, match=r"^robot: expected RobotConfig, got dict"):
        ScenarioConfig(robot={"name": "rx90b"})  # type: ignore[arg-type]


def test_replace_revalidates() -> None:
    ball = BallConfig()
    assert replace(ball, mass=1).mass == 1.0
    with pytest.raises(ConfigError, match=r"ball\.mass: must be finite"):
        replace(ball, mass=math.nan)
    cfg = ScenarioConfig()
    with pytest.raises(ConfigError, match=r"^seed: "):
        replace(cfg, seed=-5)


def test_config_error_pickles() -> None:
    err = ConfigError("ball.radius", "must be > 0, got -1", file="x.toml")
    back = pickle.loads(pickle.dumps(err))
    assert str(back) == str(err) == "x.toml: ball.radius: must be > 0, got -1"
    assert back.field_path == "ball.radius"


def test_every_range_limited_field_is_checked() -> None:
    """Each field with a lower bound rejects a value just outside it (the generic walker)."""
    for cls in SECTIONS:
        for name, info in cls.model_fields.items():
            limits = field_limits(cls, name)
            if "min" not in limits:
                continue
            lo = limits["min"]
            bad = lo if limits["min_exclusive"] else lo - 1
            if isinstance(info.default, tuple):
                bad = (bad,) * len(info.default)
            with pytest.raises(ConfigError, match=rf"^{cls._section}\.{name}: must be"):
                cls(**{name: bad})


def _float_in(meta: dict) -> st.SearchStrategy[float]:
    return st.floats(
        min_value=meta.get("min"),
        max_value=meta.get("max", meta.get("cap")),
        exclude_min=meta.get("min_exclusive", False) and "min" in meta,
        exclude_max=meta.get("max_exclusive", False) and "max" in meta,
        allow_nan=False,
        allow_infinity=False,
    )


@st.composite
def _ball_configs(draw: st.DrawFn) -> BallConfig:
    kwargs = {}
    for name, info in BallConfig.model_fields.items():
        if name == "contact_time":  # must be resolved by the default timestep (8 steps)
            kwargs[name] = draw(st.floats(0.004, 0.1))
            continue
        kwargs[name] = draw(
            st.booleans()
            if isinstance(info.default, bool)
            else _float_in(field_limits(BallConfig, name))
        )
    return BallConfig(**kwargs)


@settings(max_examples=50, deadline=None)
@given(ball=_ball_configs(), seed=st.integers(0, 2**63 - 1))
def test_round_trip_property(ball: BallConfig, seed: int) -> None:
    cfg = ScenarioConfig(ball=ball, seed=seed)
    assert config_from_dict(tomllib.loads(tomli_w.dumps(config_to_dict(cfg)))) == cfg


@pytest.mark.parametrize(
    ("data", "path"),
    [
        ({"perception": {"source": "webcam"}}, "perception.source"),
        ({"perception": {"hsv_low": [0, 300, 0]}}, "perception.hsv_low"),
        ({"perception": {"hsv_high": [10, 255]}}, "perception.hsv_high"),
        ({"perception": {"link_port": 70000}}, "perception.link_port"),
        ({"perception": {"drop_probability": 1.0}}, "perception.drop_probability"),
    ],
)
def test_perception_section_is_validated(data, path) -> None:
    with pytest.raises(ConfigError) as error:
        config_from_dict(data)
    assert error.value.field_path == path


def test_choice_fields_accept_their_choices() -> None:
    for source in ("projected", "synthetic", "rendered"):
        assert config_from_dict({"perception": {"source": source}}).perception.source == source
    assert ScenarioConfig().perception.source == "projected"


def test_the_former_perception_name_ideal_reads_as_projected() -> None:
    assert config_from_dict({"perception": {"source": "ideal"}}).perception.source == "projected"
    assert PerceptionConfig(source="ideal") == PerceptionConfig(source="projected")


def test_timestep_must_resolve_the_impact() -> None:
    with pytest.raises(ConfigError) as error:
        config_from_dict({"world": {"timestep": 0.002}})
    assert error.value.field_path == "world.timestep" and "contact_time" in error.value.reason
    assert config_from_dict({"world": {"timestep": 0.001}, "controller": {"rate_hz": 500}})


def test_controller_rate_must_divide_the_plant_rate() -> None:
    with pytest.raises(ConfigError) as error:
        config_from_dict({"controller": {"rate_hz": 700}})
    assert error.value.field_path == "controller.rate_hz"
    with pytest.raises(ConfigError):
        config_from_dict({"controller": {"rate_hz": 4000}})  # faster than the plant


def test_the_planning_section_takes_lists_and_names_bad_entries(tmp_path: Path) -> None:
    path = tmp_path / "planning.toml"
    path.write_text(
        '[planning]\nstrategies = ["moving", "direct"]\ntiming = "measured"\n'
        "[planning.moving]\nexit_up = [0.5, 1.0]\n"
    )
    cfg = load_config(path)
    assert cfg.planning.strategies == ("moving", "direct")
    assert cfg.planning.moving.exit_up == (0.5, 1.0) and cfg.planning.timing == "measured"
    for text, field, reason in (
        ("[planning.moving]\nexit_up = [1.0, -2]", "planning.moving.exit_up", ">= 0"),
        ("[planning.moving]\nexit_up = 1.5", "planning.moving.exit_up", "expected a list"),
        (
            "[planning.moving]\nexit_forward = []",
            "planning.moving.exit_forward",
            "at least one speed",
        ),
        ('[planning]\nstop_shapes = ["cartesian", "spiral"]', "planning.stop_shapes", "spiral"),
        ('[planning]\ntiming = "fast"', "planning.timing", "budget, measured"),
        ("[planning]\nbudget = 0", "planning.budget", "> 0"),
        ('[planning]\nstrategies = ["direct", 3]', "planning.strategies[1]", "expected a string"),
    ):
        path.write_text(f"{text}\n")
        with pytest.raises(ConfigError) as info:
            load_config(path)
        assert info.value.field_path.startswith(field) and reason in str(info.value), text


def test_an_unknown_strategy_is_refused_naming_the_field(robot, lut_table) -> None:
    from ballcatch.planning.planner import CatchPlanner
    from ballcatch.robot import DynamicsModel

    cfg = ScenarioConfig()
    cfg = replace(cfg, planning=replace(cfg.planning, strategies=("direct", "teleport")))
    with pytest.raises(ConfigError, match=r"planning.strategies: unknown strategy 'teleport'"):
        CatchPlanner.from_config(cfg, robot, lut_table, DynamicsModel(robot))


def test_a_strategy_owns_its_settings_and_old_flat_keys_say_where_they_went(
    tmp_path: Path,
) -> None:
    from ballcatch.planning.strategies.indirect import IndirectSettings
    from ballcatch.planning.strategies.moving import MovingSettings

    planning = ScenarioConfig().planning
    assert planning.moving == MovingSettings() and planning.indirect == IndirectSettings()
    assert STRATEGY_SETTINGS["moving"] is MovingSettings
    assert "moving" not in planning.model_fields_set  # defaults are not set
    path = tmp_path / "moved.toml"
    for table, key, value in (
        ("moving", "exit_up", "[1.0]"),
        ("moving", "refinable_transfer", "0.2"),
        ("indirect", "second_contact_step", "0.5"),
    ):
        path.write_text(f"[planning]\n{key} = {value}\n")
        with pytest.raises(ConfigError) as info:
            load_config(path)
        assert str(info.value) == f"{path}: planning.{key}: moved to [planning.{table}] {key}"
        with pytest.raises(ConfigError, match=rf"^planning\.{key}: moved to \[planning\.{table}\]"):
            config_from_dict({"planning": {key: 1.0}})
        path.write_text(f"[planning.{table}]\n{key} = {value}\n")
        cfg = load_config(path)
        assert getattr(cfg.planning, table) != getattr(ScenarioConfig().planning, table)
        save_config(cfg, tmp_path / "again.toml")
        assert load_config(tmp_path / "again.toml") == cfg
    with pytest.raises(ConfigError, match=r"^planning\.moving: expected a table"):
        config_from_dict({"planning": {"moving": 3}})
    with pytest.raises(ConfigError, match=r"^planning\.indirect\.second_contact_step: must be > 0"):
        config_from_dict({"planning": {"indirect": {"second_contact_step": 0.0}}})
    changed = replace(planning, moving={"exit_up": (0.5,)})
    assert changed.moving.exit_up == (0.5,) and changed.moving.exit_forward == (0.0, 0.15)
    assert changed.indirect == planning.indirect


def test_a_strategy_set_fixes_only_what_the_scenario_does_not_set(tmp_path: Path) -> None:
    """``[planning] strategy_set = "paper"`` brings the set's budget (0.1 s) unless the file
    writes one: a budget written equal to the default (0.010) stays too."""
    from ballcatch.planning.strategy import effective_settings

    path = tmp_path / "paper.toml"
    path.write_text('[planning]\nstrategy_set = "paper"\nbudget = 0.010\n')
    written = load_config(path).planning
    assert written.budget == effective_settings(written).budget == 0.010
    assert written.max_builds == 10  # not written: the set's
    path.write_text('[planning]\nstrategy_set = "paper"\n')
    unset = load_config(path).planning
    assert unset.budget == effective_settings(unset).budget == 0.1
    # kept through replace and a round trip through the plain dict
    assert replace(written, candidates=5).budget == 0.010
    assert replace(unset, candidates=5).budget == 0.1
    assert replace(unset, strategy_set="default").budget == 0.010
    back = config_from_dict(config_to_dict(load_config(path)))
    assert back.planning.budget == 0.1 and back == load_config(path)
    # an explicit list of strategies takes nothing from the set
    explicit = config_from_dict({"planning": {"strategy_set": "paper", "strategies": ["direct"]}})
    assert explicit.planning.budget == 0.010


def test_the_perception_choices_are_the_sources_and_their_former_names():
    from ballcatch.config import FORMER_SOURCE_NAMES, PERCEPTION_SOURCES, field_choices

    choices = field_choices(PerceptionConfig, "source")
    assert set(choices) == {*PERCEPTION_SOURCES, *FORMER_SOURCE_NAMES}
    assert set(FORMER_SOURCE_NAMES.values()) <= set(PERCEPTION_SOURCES)
