"""Real recorded flights: the Qualisys and CSV readers, the segmentation into free flights
(checked on the shipped recordings), the measurement stream, and the experiment."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ballcatch.cli import main
from ballcatch.recordings import (
    Recording,
    RecordingError,
    free_flights,
    measurements,
    read_csv_track,
    read_qualisys_tsv,
)

DATA = Path(__file__).resolve().parents[1] / "data" / "real_flights"  # a copy of the shared data
SIX = DATA / "qtm_6_throws.tsv"


@pytest.fixture(scope="module")
def six():
    return read_qualisys_tsv(SIX)


def test_the_qualisys_reader_finds_the_ball_among_the_markers(six):
    assert len(six.times) == 6282
    np.testing.assert_allclose(np.diff(six.times), 1 / 300, atol=1e-5)
    tracked = six.positions[six.tracked]
    assert 0.5 < six.tracked.mean() < 0.8
    assert 2.1 < tracked[:, 2].max() < 2.3  # thrown up to about 2.2 m, in metres (not mm)
    assert tracked[:, 2].min() > 0.0


def test_the_six_throws_give_six_free_flights_between_release_and_impact(six):
    segments = free_flights(six)
    assert len(segments) == 6
    g = np.array([0.0, 0.0, -9.81])
    for s in segments:
        assert 0.7 < s.duration < 1.2
        assert s.recording.tracked[s.start : s.stop].all()
        # one parabola through the whole segment, to about a centimetre: drag bends a second
        # of flight by that much (the largest residuals sit at the ends)
        tau = s.times - s.t0
        A = np.column_stack([np.ones_like(tau), tau, 0.5 * tau**2])
        coefficients, *_ = np.linalg.lstsq(A, s.positions, rcond=None)
        assert np.abs(A @ coefficients - s.positions).max() < 0.015
        assert np.all(np.abs(coefficients[2] - g) < 0.6)  # 2-4 % below g: drag
        # it ends at an impact (the floor, or the catching hand): within 0.1 s the ball leaves
        # the segment's parabola by more than 5 mm (or is lost)
        after = np.flatnonzero((six.times > s.t1) & (six.times < s.t1 + 0.1))
        tau_a = six.times[after] - s.t0
        fit_a = np.column_stack([np.ones_like(tau_a), tau_a, 0.5 * tau_a**2]) @ coefficients
        off = np.linalg.norm(fit_a - six.positions[after], axis=1)
        assert not six.tracked[after].all() or off.max() > 0.005
        # and starts after the hand: the samples just before it do not follow its parabola
        before = np.flatnonzero((six.times < s.t0 - 0.05) & (six.times > s.t0 - 0.15))
        if len(before) and six.tracked[before].all():
            tau_b = six.times[before] - s.t0
            fit = np.column_stack([np.ones_like(tau_b), tau_b, 0.5 * tau_b**2]) @ coefficients
            assert np.abs(fit - six.positions[before]).max() > 0.002


def test_the_measurement_stream_resamples_a_segment(six):
    segment = free_flights(six)[0]
    stream = measurements(segment, rate=150.0)
    times = np.array([m.t_capture for m in stream])
    np.testing.assert_allclose(np.diff(times), 1 / 150, atol=1e-12)
    assert times[0] == segment.t0 and times[-1] <= segment.t1
    np.testing.assert_allclose(stream[10].position, segment.position(times[10]), atol=1e-12)
    noisy = measurements(segment, noise=0.002, rng=np.random.default_rng(1))
    spread = np.std([m.position - c.position for m, c in zip(noisy, stream, strict=True)])
    assert 0.0015 < spread < 0.0025


def test_malformed_recordings_are_refused_with_the_line_named(tmp_path):
    lines = SIX.read_text().splitlines()
    broken = tmp_path / "broken.tsv"
    broken.write_text("\n".join([*lines[:14], lines[14].replace("0.000", "x.yz", 1)]) + "\n")
    with pytest.raises(RecordingError, match=r"broken\.tsv:15: a value is not a number"):
        read_qualisys_tsv(broken)
    short = tmp_path / "short.tsv"
    short.write_text("\n".join([*lines[:14], "\t".join(lines[14].split("\t")[:10])]) + "\n")
    with pytest.raises(RecordingError, match=r"short\.tsv:15: expected 35 numbers"):
        read_qualisys_tsv(short)
    no_header = tmp_path / "none.tsv"
    no_header.write_text("NO_OF_FRAMES\t3\n")
    with pytest.raises(RecordingError, match="no column header"):
        read_qualisys_tsv(no_header)
    track = tmp_path / "track.csv"
    track.write_text("t,x,y,z\n0.0,0,0,1\n0.01,0,0,\n0.02,0,a,1\n")
    with pytest.raises(RecordingError, match=r"track\.csv:4: a value is not a number"):
        read_csv_track(track)
    track.write_text("t,x,y,z\n0.0,0,0,1\n0.01,0,0,\n0.02,0,0.1,1\n")
    recording = read_csv_track(track)
    assert recording.tracked.tolist() == [True, False, True]


def test_a_synthetic_csv_parabola_is_one_segment():
    t = np.arange(0.0, 1.0, 1 / 300)
    p = np.column_stack([0.5 + 0.1 * t, 1.0 - 2.0 * t, 1.0 + 4.0 * t - 4.905 * t**2])
    p[(t > 0.45) & (t < 0.47)] = np.nan  # a short gap
    segments = free_flights(Recording(t, p))
    # split at the gap; each edge loses a window (the fit needs it) and half a window more
    assert [round(s.t0, 2) for s in segments] == [0.08, 0.55]


def test_the_real_flights_experiment_on_the_shipped_recordings(tmp_path, capsys):
    out = tmp_path / "rf"
    assert main(["experiment", "real-flights", "--data", str(DATA), "--out", str(out)]) == 0
    report = json.loads((out / "real_flights.json").read_text())
    assert len(report["segments"]) == 9
    assert len(list(out.glob("segment_*.png"))) == 9
    table = report["table"]
    ekf, rls = table["after_Ts"]["drag_ekf, T_s = 0.1"], table["after_Ts"]["rls, T_s = 0.1"]
    assert ekf["n"] == rls["n"] == 9
    # the targets, as measured: the EKF beats the paper's RLS 0.5 s ahead (overall), and
    # its continuously updated prediction 0.2 s before the end is within 1 cm (median)
    assert ekf["median_norm"] < rls["median_norm"]
    assert table["before_end"]["drag_ekf, ahead = 0.2"]["median_norm"] < 0.01
    assert "free-flight segments" in capsys.readouterr().out
