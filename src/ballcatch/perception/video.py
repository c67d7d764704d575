"""Tracking the ball in recorded stereo footage (real cameras or the synthetic source).

`track_videos` reads two synchronised videos frame by frame (imageio with its bundled FFmpeg),
runs the same `StereoTracker` as the simulation, and returns one row per measured frame:
``t`` (s from the first frame, at the videos' frame rate), position (m) and quality.
"""

from __future__ import annotations

import csv
import itertools
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import imageio.v2 as imageio
import numpy as np

from ballcatch.config import InputError, PerceptionConfig
from ballcatch.perception.camera import StereoRig
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.perception.stereo import Rejection, StereoFrame, StereoTracker

CSV_HEADER = ("t", "x", "y", "z", "quality")


class VideoError(InputError):
    """The videos cannot be read, or do not fit each other or the calibration."""


@dataclass(frozen=True)
class VideoTrack:
    """Result of tracking a pair of videos: the measurements, the frame rate (Hz), the number
    of frame pairs read, and the tracker's counters."""

    measurements: list[BallMeasurement]
    fps: float
    frames: int
    stats: dict[str, int]


def _frames(path: Path) -> tuple[Iterator[np.ndarray], float]:
    try:
        reader = imageio.get_reader(str(path), "ffmpeg")
    except (OSError, RuntimeError, ValueError) as error:
        first = (str(error).strip().splitlines() or [type(error).__name__])[0]
        raise VideoError(f"{path}: cannot open video ({first})") from None
    fps = float(reader.get_meta_data().get("fps", 0.0))
    if not fps > 0.0:
        raise VideoError(f"{path}: the video has no frame rate")

    def iterate() -> Iterator[np.ndarray]:
        try:
            yield from reader
        finally:
            reader.close()

    return iterate(), fps


def track_videos(
    left: str | os.PathLike,
    right: str | os.PathLike,
    rig: StereoRig,
    cfg: PerceptionConfig,
    ball_radius: float,
    on_result: Callable[[BallMeasurement | Rejection], None] | None = None,
) -> VideoTrack:
    """Track the ball through two synchronised videos of camera 1 (``left``) and camera 2.

    ``on_result`` is called with each frame's result as soon as it is made (e.g. to stream the
    measurements to the controller, and a heartbeat for a frame without one).

    Raises:
        FileNotFoundError: a video is missing.
        VideoError: unreadable video, different frame rates or lengths, or frames whose size
            is not the calibration's image size.
    """
    paths = [Path(left), Path(right)]
    for path in paths:
        if not path.is_file():
            raise FileNotFoundError(f"video not found: {path}")
    (frames1, fps1), (frames2, fps2) = _frames(paths[0]), _frames(paths[1])
    if abs(fps1 - fps2) > 1e-6 * fps1:
        raise VideoError(f"frame rates differ: {paths[0]} {fps1} Hz, {paths[1]} {fps2} Hz")
    tracker = StereoTracker(rig, cfg, ball_radius)
    size = (rig.camera1.height, rig.camera1.width, 3)
    measurements: list[BallMeasurement] = []
    count = 0
    for count, (image1, image2) in enumerate(itertools.zip_longest(frames1, frames2), start=1):
        if image1 is None or image2 is None:
            shorter = paths[0] if image1 is None else paths[1]
            raise VideoError(
                f"the videos differ in length: {shorter} ends after {count - 1} frames "
                "(are they synchronised?)"
            )
        for path, image in zip(paths, (image1, image2), strict=True):
            if image.shape != size:
                raise VideoError(
                    f"{path}: frame {count - 1} is {image.shape[1]}x{image.shape[0]}, "
                    f"the calibration's images are {size[1]}x{size[0]}"
                )
        t = (count - 1) / fps1
        frame = StereoFrame(seq=count - 1, t_capture=t, images=(image1, image2))
        result = tracker.process(frame, t_arrival=t)
        if isinstance(result, BallMeasurement):
            measurements.append(result)
        if on_result is not None:
            on_result(result)
    return VideoTrack(measurements, fps1, count, dict(tracker.stats))


def write_track_csv(measurements: list[BallMeasurement], path: str | os.PathLike) -> None:
    """CSV with the header ``t,x,y,z,quality`` (s, m, m, m, -), one row per measurement."""
    with open(path, "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(CSV_HEADER)
        for m in measurements:
            writer.writerow(
                [f"{m.t_capture:.6f}", *(f"{x:.6f}" for x in m.position), f"{m.quality:.4f}"]
            )


def read_track_csv(path: str | os.PathLike) -> np.ndarray:
    """Rows (n, 5) of a track CSV written by `write_track_csv`."""
    with open(path, newline="") as file:
        reader = csv.reader(file)
        header = next(reader, None)
        if tuple(header or ()) != CSV_HEADER:
            raise ValueError(f"{path}: expected the header {','.join(CSV_HEADER)}, got {header}")
        return np.array([[float(x) for x in row] for row in reader]).reshape(-1, 5)
