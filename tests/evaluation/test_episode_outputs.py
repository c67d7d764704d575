"""The catch directory's figure: the phases it labels (from the result and the log) and the
figure itself, for a ball that rolls off the plate in x."""

from __future__ import annotations

import io
import types

import numpy as np

from ballcatch.evaluation.episode_outputs import Mark, Scene, phases, plot_trajectory
from ballcatch.sim.episode import LOG_COLUMNS

COL = {name: i for i, name in enumerate(LOG_COLUMNS)}
RADIUS = 0.17


def rolled_off_log() -> np.ndarray:
    """3 s at 100 Hz: the ball falls onto the plate at 0.5 s, lies on it and rolls along the
    plate's x from 1 s on, over the rim at 2 s, and is on the floor from 2.6 s."""
    t = np.arange(0.0, 3.0, 0.01)
    log = np.zeros((len(t), len(LOG_COLUMNS)))
    log[:, COL["t"]] = t
    px = np.clip(t - 1.0, 0.0, None) * 0.2  # over the rim (0.17 m) from 1.85 s
    gap = np.where(t < 0.5, 1.0 - 2.0 * t, 0.0)
    gap = np.where(px > RADIUS, -(px - RADIUS), gap)  # off the plate: it falls
    log[:, COL["ball_px"]], log[:, COL["ball_gap"]] = px, gap
    log[:, COL["ball_offset"]] = px
    log[:, COL["ball_on_plate"]] = (t >= 0.5) & (px <= RADIUS)
    log[:, COL["ball_on_floor"]] = t >= 2.6
    log[:, COL["ball_x"]] = 0.5 + px
    log[:, COL["ball_z"]] = 1.0 + gap
    log[:, COL["plate_x"]], log[:, COL["plate_z"]] = 0.5, 0.9
    return log


RESULT = {
    "outcome": "dropped", "strategy": "moving", "seed": 0, "perception": "projected",
    "t_a": 0.0, "t_b": 0.1, "t_d": 0.75, "settle_time_s": None,
    "contacts": [{"kind": "rebound", "t": 0.3}, {"kind": "rebound", "t": 0.4},
                 {"kind": "catch", "t": 0.6}],
    "details": {"first_plate_contact": 0.5, "longest_on_plate_s": 1.35,
                "final_ball_position": [0.9, 0.0, 0.4], "ball_on_floor_at_end": True},
}  # fmt: skip


def test_the_phases_are_labelled_in_time_order_with_the_loss():
    marks = phases(RESULT, rolled_off_log(), RADIUS)
    assert all(isinstance(m, Mark) for m in marks)
    labels = [m.label for m in marks]
    assert labels == ["release = t_a", "t_b", "t_r1", "t_r2", "first touch", "t_c", "t_d",
                      "lost", "floor"]  # fmt: skip
    times = {m.label: m.t for m in marks}
    assert abs(times["lost"] - 1.85) < 0.011 and abs(times["floor"] - 2.6) < 1e-9
    # a caught ball: settled at the start of the contact that held plus the settle time
    log = rolled_off_log()
    log[:, COL["ball_px"]] = log[:, COL["ball_offset"]] = 0.0
    log[:, COL["ball_gap"]] = np.where(log[:, COL["t"]] < 0.5, 1.0, 0.0)
    caught = {**RESULT, "outcome": "caught", "settle_time_s": 0.4, "contacts": [
        {"kind": "catch", "t": 0.5}]}  # fmt: skip
    marks = phases(caught, log, RADIUS)
    assert [m.label for m in marks] == ["release = t_a", "t_b", "t_c", "t_d", "settled"]
    assert abs(marks[-1].t - 0.9) < 1e-9


def test_the_figure_is_drawn_for_a_ball_lost_in_x():
    log = rolled_off_log()
    measurements = np.column_stack([log[::5, 0], log[::5, 0] + 0.01, log[::5, 1:4],
                                    np.zeros((len(log[::5]), 2))])  # fmt: skip
    result = types.SimpleNamespace(to_dict=lambda: RESULT)  # what an EpisodeResult gives
    episode = types.SimpleNamespace(log=log, result=result, measurements=measurements)
    out = io.BytesIO()
    plot_trajectory(episode, out, plate_radius=RADIUS)
    png = out.getvalue()
    assert png.startswith(b"\x89PNG") and len(png) > 20_000
    out = io.BytesIO()
    plot_trajectory(episode, out)  # the built-in robot's plate without a radius
    assert out.getvalue().startswith(b"\x89PNG")
    assert Scene.of().plate_radius == RADIUS
