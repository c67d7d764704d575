"""Look-up tables of w_j + w_d: build, cache, staleness, interpolation error, Fig. 3."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from ballcatch.cli import main
from ballcatch.planning.lut import (
    GridSpec,
    ManipulabilityModel,
    ManipulabilityTable,
    exact_score,
    load_or_build,
    plate_rotation,
    table_path,
    tilt_normal,
)


@pytest.fixture
def cache(lut_cache):
    return lut_cache


@pytest.fixture
def table(lut_table):
    return lut_table  # the default grid, built once per session


def test_plate_rotation_has_the_normal_as_z(rng):
    for _ in range(20):
        n = rng.normal(size=3)
        R = plate_rotation(n)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(R[:, 2], n / np.linalg.norm(n), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_table_values_are_the_exact_ones_on_the_grid(robot, table):
    model = ManipulabilityModel(robot, wd_max=table.wd_max)
    xs, ys, zs, tilts = table.grid.axes()
    rng = np.random.default_rng(1)
    for _ in range(30):
        i, j, k, m = (rng.integers(len(a)) for a in (xs, ys, zs, tilts))
        p, n = np.array([xs[i], ys[j], zs[k]]), tilt_normal(tilts[m])
        exact = exact_score(model, p, plate_rotation(n))[0]
        assert table.score[i, j, k, m] == pytest.approx(exact, abs=1e-12)
        assert table.lookup(p, n)[0] == pytest.approx(exact, abs=1e-9)


def test_interpolation_error_is_bounded_on_random_points(robot, table):
    """Inside the reachable part of the table (all 16 corners of the cell reachable)."""
    model = ManipulabilityModel(robot, wd_max=table.wd_max)
    xs, ys, zs, tilts = table.grid.axes()
    reachable = RegularGridInterpolator(table.grid.axes(), (table.score > 0).astype(float))
    rng = np.random.default_rng(2)
    errors = []
    while len(errors) < 150:
        p = rng.uniform([xs[0], ys[0], zs[0]], [xs[-1], ys[-1], zs[-1]])
        tilt = rng.uniform(tilts[0], tilts[-1])
        if reachable(np.append(p, tilt))[0] < 1.0:
            continue
        n = tilt_normal(tilt)
        errors.append(table.lookup(p, n)[0] - exact_score(model, p, plate_rotation(n))[0])
    errors = np.abs(errors)
    # measured on 400 points: median 0.008, 95th percentile 0.046, max 0.24 (where the best
    # IK branch switches); the score ranges over 0..2
    assert np.median(errors) < 0.02
    assert np.percentile(errors, 95) < 0.08
    assert errors.max() < 0.4


def test_outside_the_table_is_unreachable(table):
    assert table.lookup([3.0, 0.0, 1.0], [0.0, 0.0, 1.0])[0] == 0.0


def test_cached_table_is_reused_and_a_stale_one_rebuilt(robot, tmp_path):
    grid = GridSpec(
        x=(0.5, 0.6, 0.05), y=(0.0, 0.1, 0.05), z=(0.8, 0.9, 0.05), tilt_deg=(0.0, 30.0, 30.0)
    )
    first = load_or_build(robot, grid, directory=tmp_path, progress=False)
    path = table_path(robot, grid, tmp_path)
    assert path.is_file()
    again = load_or_build(robot, grid, directory=tmp_path, progress=False)
    np.testing.assert_array_equal(again.score, first.score)
    # a table whose key does not match (another model or code version) is rebuilt
    stale = dataclasses.replace(first, score=np.zeros_like(first.score), key="0" * 16)
    stale.save(path)
    rebuilt = load_or_build(robot, grid, directory=tmp_path, progress=False)
    np.testing.assert_array_equal(rebuilt.score, first.score)
    path.write_bytes(b"not a table")  # a corrupt file is rebuilt too, with a warning
    with pytest.warns(RuntimeWarning, match="unreadable look-up-table cache"):
        assert load_or_build(robot, grid, directory=tmp_path, progress=False).key == first.key
    assert isinstance(ManipulabilityTable.load(path), ManipulabilityTable)


def test_lut_build_and_fig3_commands(robot, table, cache, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("BALLCATCH_CACHE", str(cache))
    config = tmp_path / "arm.toml"
    config.write_text(f'[robot]\nname = "{robot.name}"\n')
    assert main(["lut", "build", "--config", str(config)]) == 0
    assert "up to date" in capsys.readouterr().out  # the module fixture built it already
    plot = ["plot", "manipulability", "--x", "0.45", "0.5", "0.55", "--out", str(tmp_path)]
    assert main([*plot, "--config", str(config)]) == 0
    assert (tmp_path / "fig3_manipulability.png").stat().st_size > 20_000
