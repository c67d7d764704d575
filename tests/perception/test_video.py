"""`ballcatch track` on stereo videos written by the synthetic source through H.264; swapped
or identical videos and wrong calibrations refused."""

from __future__ import annotations

import cv2
import imageio.v2 as imageio
import numpy as np
import pytest

from ballcatch.cli import main
from ballcatch.config import ScenarioConfig, replace
from ballcatch.perception.calibration import load_stereo_calibration
from ballcatch.perception.camera import StereoRig, stereo_rig
from ballcatch.perception.video import (
    MIN_PAIRED_FRAMES,
    StereoMismatchError,
    VideoError,
    read_track_csv,
    stereo_mismatch,
    track_videos,
)
from ballcatch.sim.videos import write_flight_videos


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    out = tmp_path_factory.mktemp("videos")
    return write_flight_videos(ScenarioConfig(), out, duration=0.25, quality=7, seed=2)


def test_track_command_recovers_the_throw_from_the_videos(videos, tmp_path, capsys):
    out = tmp_path / "track.csv"
    code = main(
        [
            "track",
            "--left",
            str(videos.left),
            "--right",
            str(videos.right),
            "--calib",
            str(videos.calibration),
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    assert out.read_text().splitlines()[0] == "t,x,y,z,quality"
    track = read_track_csv(out)
    truth = np.loadtxt(videos.truth, delimiter=",", skiprows=1)
    assert len(track) >= 0.9 * len(truth)
    frames = np.round(track[:, 0] * 150).astype(int)
    np.testing.assert_allclose(track[:, 0], frames / 150.0, atol=1e-6)  # t at the video rate
    errors = track[:, 1:4] - truth[frames, 1:4]
    assert np.abs(errors).max() < 0.006  # H.264 and chroma subsampling: millimetres
    assert np.all((track[:, 4] > 0.5) & (track[:, 4] <= 1.0))


def test_mismatched_frame_rates_are_refused(videos, tmp_path):
    slow = tmp_path / "slow.mp4"
    with imageio.get_writer(str(slow), "ffmpeg", fps=100, macro_block_size=16) as writer:
        for frame in imageio.get_reader(str(videos.left), "ffmpeg"):
            writer.append_data(frame)
            break
    rig = load_stereo_calibration(videos.calibration)
    cfg = ScenarioConfig()
    with pytest.raises(VideoError, match="frame rates differ"):
        track_videos(videos.left, slow, rig, cfg.perception, cfg.ball.radius)


def test_frames_of_the_wrong_size_are_refused(videos, tmp_path):
    small = tmp_path / "small.mp4"
    with imageio.get_writer(str(small), "ffmpeg", fps=150, macro_block_size=16) as writer:
        writer.append_data(np.zeros((480, 640, 3), np.uint8))
    rig = load_stereo_calibration(videos.calibration)
    cfg = ScenarioConfig()
    with pytest.raises(VideoError, match="640x480"):
        track_videos(small, small, rig, cfg.perception, cfg.ball.radius)


def test_missing_inputs_are_clear_errors(videos, tmp_path, capsys):
    args = [
        "track",
        "--left",
        str(tmp_path / "nope.mp4"),
        "--right",
        str(videos.right),
        "--calib",
        str(videos.calibration),
        "--out",
        str(tmp_path / "t.csv"),
    ]
    assert main(args) == 2
    assert "nope.mp4" in capsys.readouterr().err
    bad_calib = tmp_path / "bad.yaml"
    bad_calib.write_text("%YAML:1.0\n---\nimage_width: 1280\n")
    args[2], args[6] = str(videos.left), str(bad_calib)
    assert main(args) == 2
    assert "missing key" in capsys.readouterr().err


def test_tracker_in_its_own_process_streams_to_the_controller_over_tcp(videos, tmp_path):
    """As in the paper: the tracking PC sends the positions to the control PC over TCP."""
    import subprocess
    import sys

    from ballcatch.perception.link import MeasurementReceiver

    out = tmp_path / "track.csv"
    with MeasurementReceiver("127.0.0.1", 0) as receiver:
        process = subprocess.run(
            [
                sys.executable,
                "-m",
                "ballcatch.cli",
                "track",
                "--left",
                str(videos.left),
                "--right",
                str(videos.right),
                "--calib",
                str(videos.calibration),
                "--out",
                str(out),
                "--send",
                f"127.0.0.1:{receiver.port}",
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert process.returncode == 0, process.stderr
        track = read_track_csv(out)
        received = receiver.wait_for(len(track), timeout=5.0)
        assert receiver.wait_connection_lost(timeout=5.0)  # the tracker closed: reported
    assert len(received) == len(track)
    np.testing.assert_allclose([m.position for m in received], track[:, 1:4], atol=1e-6)
    assert [m.seq for m in received] == sorted(m.seq for m in received)


def test_videos_of_different_lengths_are_refused(videos, tmp_path):
    short = tmp_path / "short.mp4"
    with imageio.get_writer(str(short), "ffmpeg", fps=150, macro_block_size=16) as writer:
        for k, frame in enumerate(imageio.get_reader(str(videos.right), "ffmpeg")):
            if k >= 10:
                break
            writer.append_data(frame)
    rig = load_stereo_calibration(videos.calibration)
    cfg = ScenarioConfig()
    with pytest.raises(VideoError, match="differ in length"):
        track_videos(videos.left, short, rig, cfg.perception, cfg.ball.radius)


def _reset_after_first_bytes(server) -> None:
    """Accept one connection, read a little, then reset it (a controller that dies)."""
    import socket
    import struct

    conn, _ = server.accept()
    conn.recv(200)
    conn.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    conn.close()
    server.close()


@pytest.mark.parametrize("failure", ["refused", "reset"])
def test_track_send_with_a_dead_link_still_writes_its_csv(videos, tmp_path, capsys, failure):
    import socket
    import threading

    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    if failure == "refused":
        server.close()  # nothing listens
    else:
        threading.Thread(target=_reset_after_first_bytes, args=(server,), daemon=True).start()
    out = tmp_path / "track.csv"
    args = ["track", "--left", str(videos.left), "--right", str(videos.right)]
    args += ["--calib", str(videos.calibration), "--out", str(out)]
    assert main([*args, "--send", f"127.0.0.1:{port}"]) == 1
    err = capsys.readouterr().err
    assert "link to 127.0.0.1:" in err and "written to" in err
    reference = tmp_path / "reference.csv"
    assert main([*args[:-1], str(reference)]) == 0  # the same track without --send
    assert out.read_text() == reference.read_text()
    assert len(read_track_csv(out)) > 20


def _track_args(left, right, calibration, out):
    return ["track", "--left", str(left), "--right", str(right), "--calib", str(calibration),
            "--out", str(out)]  # fmt: skip


@pytest.mark.parametrize(
    ("pair", "message"),
    [
        (("right", "left"), "the two views disagree"),  # swapped
        (("left", "left"), "identical images"),
        (("right", "right"), "identical images"),
    ],
)
def test_swapped_or_identical_videos_are_refused(videos, tmp_path, capsys, pair, message):
    out = tmp_path / "track.csv"
    left, right = (getattr(videos, side) for side in pair)
    assert main(_track_args(left, right, videos.calibration, out)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("ballcatch: error: ")
    assert message in err
    assert str(left) in err and str(right) in err and str(videos.calibration) in err
    assert not out.exists()  # no track that looks valid


def _rotated(axis, degrees):
    R, _ = cv2.Rodrigues(np.radians(degrees) * np.asarray(axis, dtype=float))
    return R


@pytest.mark.parametrize(
    ("wrong", "message"),
    [
        ("rotation", "the two views disagree"),  # R off by 1 degree about camera 1's x
        ("baseline", "the two views disagree"),  # T 1.5 times too long
        ("other_rig", "of the size the calibration's depths give"),  # a 1.5 m rig's file
        ("ball", "views disagree|of the size"),  # a 15 cm ball configured: size x20
    ],
)
def test_a_wrong_calibration_is_refused(videos, wrong, message):
    cfg = ScenarioConfig()
    rig = load_stereo_calibration(videos.calibration)
    radius = cfg.ball.radius
    c1, c2 = rig.camera1, rig.camera2
    if wrong == "rotation":
        rig = StereoRig.from_relative(c1, c2.K, c2.dist, _rotated([1, 0, 0], 1.0) @ rig.R, rig.T)
    elif wrong == "baseline":
        rig = StereoRig.from_relative(c1, c2.K, c2.dist, rig.R, 1.5 * rig.T)
    elif wrong == "other_rig":
        rig = stereo_rig(replace(cfg.cameras, baseline=1.5))
    else:
        radius = 0.15
    sent = []
    with pytest.raises(StereoMismatchError, match=message):
        track_videos(videos.left, videos.right, rig, cfg.perception, radius, sent.append)
    assert len(sent) < MIN_PAIRED_FRAMES  # a stream to the controller stops at the verdict


def test_a_consistent_pair_passes_the_stereo_checks(videos):
    cfg = ScenarioConfig()
    rig = load_stereo_calibration(videos.calibration)
    track = track_videos(videos.left, videos.right, rig, cfg.perception, cfg.ball.radius)
    assert stereo_mismatch(track.stats, 0, track.frames, track.size_ratio) is None
    assert all(0.9 < r < 1.05 for r in track.size_ratio)
    assert not any(track.stats.get(f"rejected {r}") for r in ("epipolar", "size"))
