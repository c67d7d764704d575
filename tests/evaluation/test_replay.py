"""The replay page of a catch directory: its figure (the moving ball, plate and arm per frame,
the paths and contacts), self-contained (plotly.js embedded, nothing from the network), and
(slow) drawn by headless Chromium."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from ballcatch.evaluation.episode_outputs import Scene, write_episode
from ballcatch.evaluation.replay import MAX_FRAMES, RunLog, arm_points, replay_figure, write_replay
from ballcatch.sim.episode import run_episode
from ballcatch.sim.throws import DEFAULT_THROWS


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, short_cfg, lut_table):
    """The toss caught in a 1.5 s episode, written as ``ballcatch catch`` writes it."""
    out = tmp_path_factory.mktemp("replay") / "toss"
    episode = run_episode(short_cfg, DEFAULT_THROWS["toss"], seed=0, perception="projected",
                          table=lut_table)  # fmt: skip
    write_episode(episode, out, cfg=short_cfg)
    return out


def test_the_directory_records_the_scene_the_replay_needs(run_dir, short_cfg, robot):
    scene = Scene.load(run_dir / "scene.json")
    assert scene == Scene("rx90b", "rigid", robot.plate_radius, short_cfg.ball.radius)
    assert json.loads((run_dir / "scene.json").read_text())["plate_radius"] == robot.plate_radius


def test_the_arm_follows_the_robots_kinematics(run_dir, robot):
    run = RunLog.load(run_dir)
    rows = [0, len(run.t) // 2, len(run.t) - 1]
    points = arm_points("rx90b", run.q[rows])
    assert points.shape == (3, 6, 3)
    np.testing.assert_allclose(points[:, 0], 0.0, atol=1e-12)  # the base at the origin
    np.testing.assert_allclose(points[:, 4], robot.wrist_points(run.q[rows]), atol=1e-9)
    # the tool beyond the wrist: the plate centre d6 along the plate normal (the logged truth)
    reach = np.linalg.norm(run.plate[rows] - points[:, 4], axis=1)
    np.testing.assert_allclose(reach, robot.geometry.d6, atol=2e-3)


def test_the_figure_moves_ball_plate_and_arm_through_the_episode(run_dir):
    run = RunLog.load(run_dir)
    figure = replay_figure(run)
    names = [trace.name for trace in figure.data]
    assert names[:5] == ["ball", "plate", "arm (joint axes)", "ball path", "plate path"]
    assert "planned contacts (plate centre)" in names and "ball touches the plate" in names
    frames = figure.frames
    assert len(frames) == min(MAX_FRAMES, len(run.t))
    assert float(frames[0].name) == run.t[0] and float(frames[-1].name) == pytest.approx(run.t[-1])
    assert all(list(frame.traces) == [0, 1, 2] for frame in frames)
    assert len(figure.layout.sliders[0].steps) == len(frames)
    assert [b.label for b in figure.layout.updatemenus[0].buttons] == ["play", "pause"]
    # the last frame: the ball a sphere of its radius at its last logged centre, the plate a
    # disc of its radius about its centre and across its normal, the arm ending at the plate
    ball, plate, arm = (np.column_stack([d.x, d.y, d.z]) for d in frames[-1].data)
    np.testing.assert_allclose(np.linalg.norm(ball - run.ball[-1], axis=1),
                               run.scene.ball_radius, atol=2e-4)  # fmt: skip
    np.testing.assert_allclose(plate[0], run.plate[-1], atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(plate[1:] - plate[0], axis=1),
                               run.scene.plate_radius, atol=2e-4)  # fmt: skip
    np.testing.assert_allclose((plate[1:] - plate[0]) @ run.normal[-1], 0.0, atol=2e-4)
    np.testing.assert_allclose(arm[-1], run.plate[-1], atol=1e-4)
    # a decimated replay keeps the first and the last row
    short = replay_figure(run, max_frames=7)
    assert len(short.frames) == 7 and float(short.frames[-1].name) == pytest.approx(run.t[-1])


def test_the_page_is_one_file_that_loads_nothing_from_the_network(run_dir, tmp_path):
    path = write_replay(run_dir)
    assert path == run_dir / "replay.html"
    page = path.read_text()
    assert path.stat().st_size < 8e6
    assert re.search(r"\* plotly\.js v\d", page)  # the library itself, embedded
    assert not re.search(r"<script[^>]+src=|<link[^>]|<iframe", page)
    data = page[page.index("Plotly.newPlot(") :]  # the figure, after the embedded library
    assert "http://" not in data.replace("http://www.w3.org", "") and "https://" not in data
    assert data.count('"name":"') >= MAX_FRAMES and "moving catch: caught" in data
    other = write_replay(run_dir, tmp_path / "elsewhere.html", max_frames=10)
    assert other == tmp_path / "elsewhere.html" and other.stat().st_size < path.stat().st_size
    with pytest.raises(FileNotFoundError, match=r"no log\.csv"):
        write_replay(tmp_path)


@pytest.mark.slow
def test_headless_chromium_draws_the_replay(run_dir, tmp_path):
    from matplotlib.image import imread

    page = write_replay(run_dir)
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    assert browser, "chromium is missing: `make test` installs Debian's chromium package"
    shot = tmp_path / "replay.png"
    subprocess.run(
        [browser, "--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1200,900",
         "--virtual-time-budget=10000", f"--screenshot={shot}", page.as_uri()],
        capture_output=True, text=True, timeout=180, check=True,
    )  # fmt: skip
    image = imread(shot)[..., :3]  # (900, 1200, 3) in [0, 1]
    assert image.shape[:2] == (900, 1200)
    assert len(np.unique((image * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50
    # the 3-D scene (WebGL; the middle of the page, away from the legend, buttons and slider)
    # drew the ball: orange pixels (shaded), and the plate: blue ones
    r, g, b = (image[150:700, 300:1000, i] for i in range(3))
    orange = (r > 0.6) & (g > 0.3) & (g < 0.75) & (b < 0.25)
    blue = (b > 0.45) & (r < 0.45) & (b > r + 0.15)
    assert orange.sum() > 200 and blue.sum() > 200


def test_the_replay_command_writes_the_page_and_refuses_a_directory_without_a_log(
    run_dir, tmp_path, capsys
):
    from ballcatch.cli import main

    page = tmp_path / "page.html"
    assert main(["replay", str(run_dir), "--out", str(page), "--frames", "20"]) == 0
    assert str(page) in capsys.readouterr().out
    assert page.stat().st_size > 1_000_000  # plotly.js is in the page
    assert main(["replay", str(tmp_path)]) == 2
    assert "no log.csv" in capsys.readouterr().err
