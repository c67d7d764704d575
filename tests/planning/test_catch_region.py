"""The catch region, the table's tilts and the thrower's direction come from the scenario's
``[catch_region]``: defaults, validation, tilt normals towards any azimuth, a custom table, and
the callers that build or load a table from a scenario."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math

import numpy as np
import pytest

from ballcatch.cli import main
from ballcatch.config import (
    CatchRegionConfig,
    ConfigError,
    ScenarioConfig,
    config_from_dict,
    load_config,
    replace,
)
from ballcatch.planning.lut import (
    TABLE_VERSION,
    GridSpec,
    ManipulabilityModel,
    ManipulabilityTable,
    exact_score,
    load_or_build,
    plate_rotation,
    table_key,
    table_path,
    tilt_normal,
)
from ballcatch.planning.measures import FREE_FRACTION

#: A small region in front of the robot, the thrower on +x: 3 x 3 x 3 positions, 2 tilts.
SMALL = {
    "x": [0.4, 0.5, 0.05],
    "y": [-0.05, 0.05, 0.05],
    "z": [0.8, 0.9, 0.05],
    "tilt_deg": [0.0, 30.0, 30.0],
    "thrower_azimuth_deg": 0.0,
}


def _empty_table(grid: GridSpec) -> ManipulabilityTable:
    shape = tuple(len(a) for a in grid.axes())
    zeros = np.zeros(shape)
    return ManipulabilityTable(grid, zeros, zeros, zeros, 1.0, "0" * 16)


@pytest.fixture(scope="module")
def small_grid() -> GridSpec:
    return GridSpec.from_config(config_from_dict({"catch_region": SMALL}))


@pytest.fixture(scope="module")
def small_table(robot, small_grid, tmp_path_factory):
    directory = tmp_path_factory.mktemp("small_lut")
    return directory, load_or_build(robot, small_grid, directory=directory, progress=False)


# --- defaults -------------------------------------------------------------------------------


def test_the_default_scenario_gives_the_old_grid_and_its_key(robot):
    grid = GridSpec.from_config(ScenarioConfig())
    assert grid == GridSpec(
        x=(0.25, 0.85, 0.05),
        y=(-0.6, 0.8, 0.05),
        z=(0.2, 1.6, 0.05),
        tilt_deg=(0.0, 75.0, 7.5),
        thrower_azimuth_deg=90.0,
    )
    assert grid == GridSpec()
    assert [len(a) for a in grid.axes()] == [13, 29, 29, 11]  # 120 263 poses
    # the key as it was computed before the region was configurable (no azimuth in the hash)
    old = {
        "x": [0.25, 0.85, 0.05],
        "y": [-0.6, 0.8, 0.05],
        "z": [0.2, 1.6, 0.05],
        "tilt_deg": [0.0, 75.0, 7.5],
    }
    digest = hashlib.sha256()
    digest.update(robot.robot_xml.read_bytes())
    digest.update(json.dumps(old, sort_keys=True).encode())
    digest.update(f"v{TABLE_VERSION} free={FREE_FRACTION}".encode())
    assert table_key(robot, grid) == digest.hexdigest()[:16]
    # another azimuth is another table
    turned = dataclasses.replace(grid, thrower_azimuth_deg=0.0)
    assert table_key(robot, turned) != table_key(robot, grid)


def test_the_default_tilt_normal_is_towards_plus_y_exactly():
    for tilt in (0.0, 7.5, 45.0, 75.0):
        a = math.radians(tilt)
        assert tilt_normal(tilt).tolist() == [0.0, math.sin(a), math.cos(a)]
        assert GridSpec().normal(tilt).tolist() == [0.0, math.sin(a), math.cos(a)]


# --- tilt normals towards the thrower and back ----------------------------------------------


@pytest.mark.parametrize("azimuth", [0.0, 90.0, 180.0, -90.0, 30.0, 225.0, 450.0])
def test_tilt_normals_point_towards_the_thrower_and_read_back(azimuth):
    grid = GridSpec(
        x=(0.4, 0.5, 0.05),
        y=(0.0, 0.1, 0.05),
        z=(0.8, 0.9, 0.05),
        tilt_deg=(0.0, 75.0, 7.5),
        thrower_azimuth_deg=azimuth,
    )
    table = _empty_table(grid)
    b = math.radians(azimuth)
    towards = np.array([math.cos(b), math.sin(b)])
    tilts = np.array([0.0, 7.5, 20.0, 37.5, 60.0, 75.0])
    normals = np.array([grid.normal(t) for t in tilts])
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
    # the horizontal part points at the thrower, sin(tilt) long
    np.testing.assert_allclose(
        normals[:, :2], np.sin(np.radians(tilts))[:, None] * towards, atol=1e-12
    )
    np.testing.assert_allclose(table._tilt(normals), tilts, atol=1e-9)  # vectorised
    for t, n in zip(tilts, normals, strict=True):
        assert float(table._tilt(n)) == pytest.approx(t, abs=1e-9)
        assert float(table._tilt(3.0 * n)) == pytest.approx(t, abs=1e-9)  # any length
        # tilted away from the thrower reads negative
        away = np.array([-n[0], -n[1], n[2]])
        assert float(table._tilt(away)) == pytest.approx(-t, abs=1e-9)
    # a sideways component (perpendicular to the thrower's direction) is ignored
    side = np.array([-math.sin(b), math.cos(b), 0.0])
    n = grid.normal(30.0) + 0.2 * side
    assert float(table._tilt(n)) == pytest.approx(30.0, abs=1e-9)


def test_a_normal_towards_plus_y_is_untilted_for_a_thrower_on_plus_x():
    table = _empty_table(GridSpec(tilt_deg=(0.0, 75.0, 7.5), thrower_azimuth_deg=0.0))
    assert float(table._tilt(tilt_normal(40.0))) == pytest.approx(0.0, abs=1e-9)
    assert float(table._tilt(tilt_normal(40.0, 0.0))) == pytest.approx(40.0, abs=1e-9)
    np.testing.assert_allclose(tilt_normal(30.0, 0.0), [0.5, 0.0, math.sqrt(3) / 2], atol=1e-15)


# --- a custom region ------------------------------------------------------------------------


def test_a_small_region_towards_plus_x_builds_and_looks_up(robot, small_grid, small_table):
    directory, table = small_table
    assert table.grid == small_grid and table.score.shape == (3, 3, 3, 2)
    assert (table.score > 0).mean() > 0.5  # in front of the robot: mostly reachable
    model = ManipulabilityModel(robot, wd_max=table.wd_max)
    xs, ys, zs, tilts = small_grid.axes()
    differs_from_plus_y = 0
    for i, j, k, m in np.ndindex(table.score.shape):
        p, n = np.array([xs[i], ys[j], zs[k]]), small_grid.normal(tilts[m])
        exact = exact_score(model, p, plate_rotation(n))[0]
        assert table.score[i, j, k, m] == pytest.approx(exact, abs=1e-12)
        assert table.lookup(p, n)[0] == pytest.approx(exact, abs=1e-9)
        plus_y = exact_score(model, p, plate_rotation(tilt_normal(tilts[m])))[0]
        differs_from_plus_y += abs(plus_y - exact) > 1e-6
    assert differs_from_plus_y > 0  # the tilts were taken towards +x, not +y

    i, j, k = 1, 1, 1
    p = np.array([xs[i], ys[j], zs[k]])
    assert table.score[i, j, k, 1] > 0
    # tilted 30 degrees away from the thrower, or towards +y: outside the table's tilts or
    # read as untilted
    away = np.array([-0.5, 0.0, math.sqrt(3) / 2])
    assert table.lookup(p, away)[0] == 0.0
    assert table.lookup(p, tilt_normal(30.0))[0] == pytest.approx(table.score[i, j, k, 0])
    # outside the region: 0
    for outside in ([0.55, 0.0, 0.85], [0.45, 0.1, 0.85], [0.45, 0.0, 0.7], [0.35, 0.0, 0.85]):
        assert table.lookup(outside, small_grid.normal(0.0))[0] == 0.0

    # saved with its azimuth, loaded as it was, not rebuilt
    path = table_path(robot, small_grid, directory)
    assert ManipulabilityTable.load(path).grid == small_grid
    mtime = path.stat().st_mtime_ns
    again = load_or_build(robot, small_grid, directory=directory, progress=False)
    assert again.key == table.key and path.stat().st_mtime_ns == mtime


def test_fig3_planes_use_the_tables_own_thrower(small_grid, small_table):
    from ballcatch.planning.figures import manipulability_planes

    _, table = small_table
    xs, ys, zs, _ = small_grid.axes()
    # nodes where the tilted plate (towards +x) is the best orientation
    better = (table.score[..., 1] > table.score[..., 0]) & (table.wd[..., 1] != table.wd[..., 0])
    assert better.any()
    i = int(np.argwhere(better)[0][0])
    y, z, (plane,) = manipulability_planes(table, [float(xs[i])], resolution=0.05)
    np.testing.assert_allclose(y, ys, atol=1e-9)
    np.testing.assert_allclose(z, zs, atol=1e-9)
    # (the planes' last row and column can fall a rounding error outside the table: NaN there)
    nodes = [(j, k) for j, k in np.argwhere(better[i]) if j < len(ys) - 1 and k < len(zs) - 1]
    assert len(nodes) >= 2
    for j, k in nodes:
        assert plane[k, j] == pytest.approx(table.wd[i, j, k, 1], abs=1e-9)


# --- validation -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("values", "path", "message"),
    [
        ({"x": [0.85, 0.25, 0.05]}, "catch_region.x[1]", "must be > the low end x[0] = 0.85"),
        ({"y": [0.3, 0.3, 0.05]}, "catch_region.y[1]", "must be > the low end"),
        ({"y": [0.0, 0.5, 0.0]}, "catch_region.y[2]", "the step must be > 0, got 0"),
        ({"z": [0.2, 1.6, -0.05]}, "catch_region.z[2]", "the step must be > 0"),
        ({"z": [0.2, 0.3, 0.5]}, "catch_region.z[2]", "must be <= the range"),
        ({"x": [0.2, 0.5, 0.07]}, "catch_region.x[2]", "whole steps"),
        ({"tilt_deg": [0.0, 90.0, 7.5]}, "catch_region.tilt_deg", "must be in [0, 90), got 90"),
        ({"tilt_deg": [-7.5, 30.0, 7.5]}, "catch_region.tilt_deg", "must be in [0, 90)"),
        ({"tilt_deg": [30.0, 0.0, 7.5]}, "catch_region.tilt_deg[1]", "must be > the low end"),
        ({"tilt_deg": [0.0, 30.0, 45.0]}, "catch_region.tilt_deg[2]", "<= the range"),
        ({"thrower_azimuth_deg": math.nan}, "catch_region.thrower_azimuth_deg", "finite"),
        ({"thrower_azimuth_deg": math.inf}, "catch_region.thrower_azimuth_deg", "finite"),
        ({"thrower_azimuth_deg": "north"}, "catch_region.thrower_azimuth_deg", "a number"),
        ({"x": [0.2, 0.5]}, "catch_region.x", "expected 3 numbers, got 2"),
        ({"y": [0.0, "a", 0.05]}, "catch_region.y[1]", "expected a number"),
        ({"azimuth": 0.0}, "catch_region.azimuth", "unknown key"),
    ],
)
def test_bad_values_name_the_field(values, path, message):
    with pytest.raises(ConfigError) as error:
        config_from_dict({"catch_region": values})
    assert error.value.field_path == path
    assert message in str(error.value)


def test_direct_construction_and_files_are_validated(tmp_path):
    with pytest.raises(ConfigError, match=r"^catch_region\.x\[2\]: the step must be > 0"):
        CatchRegionConfig(x=(0.2, 0.5, 0.0))
    with pytest.raises(ConfigError, match=r"catch_region\.z\[1\]"):
        replace(CatchRegionConfig(), z=(1.0, 0.5, 0.05))
    path = tmp_path / "bad.toml"
    path.write_text("[catch_region]\nthrower_azimuth_deg = nan\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: catch_region\.thrower_azimuth_deg: "):
        load_config(path)


def test_a_region_from_toml(tmp_path):
    path = tmp_path / "region.toml"
    path.write_text(
        "[catch_region]\nx = [0.3, 0.6, 0.1]\ntilt_deg = [0, 60, 15]\nthrower_azimuth_deg = -45\n"
    )
    grid = GridSpec.from_config(load_config(path))
    assert grid == GridSpec(
        x=(0.3, 0.6, 0.1),
        y=(-0.6, 0.8, 0.05),
        z=(0.2, 1.6, 0.05),
        tilt_deg=(0.0, 60.0, 15.0),
        thrower_azimuth_deg=-45.0,
    )
    assert GridSpec.from_config(load_config(path).catch_region) == grid
    np.testing.assert_allclose(grid.axes()[0], [0.3, 0.4, 0.5, 0.6], atol=1e-12)
    np.testing.assert_allclose(grid.thrower_direction, [0.5**0.5, -(0.5**0.5), 0.0], atol=1e-15)


# --- the callers pass the scenario's grid ---------------------------------------------------


class _Asked(Exception):
    pass


def _recording(calls: list):
    def fake(robot, grid=None, *args, **kwargs):
        calls.append(grid)
        raise _Asked

    return fake


def test_episode_campaign_and_oracle_ask_for_the_scenarios_grid(robot, small_grid, monkeypatch):
    from ballcatch.config import config_to_dict
    from ballcatch.evaluation import campaign, oracle
    from ballcatch.planning import lut
    from ballcatch.sim import episode
    from ballcatch.sim.throws import DEFAULT_THROWS

    cfg = config_from_dict({"catch_region": SMALL})
    calls: list = []
    monkeypatch.setattr(lut, "load_or_build", _recording(calls))
    monkeypatch.setattr(episode, "load_or_build", _recording(calls))
    monkeypatch.setattr(campaign, "_TABLE", None)
    monkeypatch.setattr(oracle, "_TABLE", None)
    monkeypatch.setattr(oracle, "_ROBOT", None)

    with pytest.raises(_Asked):
        episode.make_planner(cfg, robot, None, None)
    throw = DEFAULT_THROWS["lob"].to_dict()
    record = campaign.run_job(campaign.Job(0, throw, config_to_dict(cfg), 0, None))
    assert "_Asked" in record["error"]
    record = oracle.run_oracle_job(oracle.OracleJob(0, throw, config_to_dict(cfg), False, 0))
    assert "_Asked" in record["error"]
    assert calls == [small_grid] * 3

    # a worker's table of another region is not reused
    monkeypatch.setattr(campaign, "_TABLE", _empty_table(GridSpec()))
    campaign.run_job(campaign.Job(0, throw, config_to_dict(cfg), 0, None))
    assert calls[-1] == small_grid and len(calls) == 4


def test_lut_build_command_builds_the_scenarios_table(
    robot, small_grid, small_table, tmp_path, capsys
):
    directory, _ = small_table
    config = tmp_path / "region.toml"
    lines = [f"{k} = {json.dumps(v)}" for k, v in SMALL.items()]
    config.write_text(f'[robot]\nname = "{robot.name}"\n[catch_region]\n' + "\n".join(lines) + "\n")
    assert main(["lut", "build", "--config", str(config), "--dir", str(directory)]) == 0
    out = capsys.readouterr().out
    assert "up to date" in out and str(table_path(robot, small_grid, directory)) in out
    assert "54 poses" in out
