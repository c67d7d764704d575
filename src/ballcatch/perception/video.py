"""Tracking the ball in recorded stereo footage (real cameras or the synthetic source).

`track_videos` reads two synchronised videos frame by frame (imageio with its bundled FFmpeg),
runs the same `StereoTracker` as the simulation, and returns one row per measured frame:
``t`` (s from the first frame, at the videos' frame rate), position (m) and quality.

Left and right must be two views of one scene through the calibration's rig. Swapped videos,
the same video twice or another rig's calibration still give blobs in both images, and some
pairs of them pass the per-frame checks by chance (a swapped pair near the rig's plane of
symmetry satisfies the epipolar constraint): such tracks are refused as a whole
(`StereoMismatchError`), from two counts over the frames:

* identical images: the two frames of a pair (nearly) equal, on more than half of the frames;
* stereo inconsistency: of the frames where both cameras found a ball candidate, more than
  `MAX_INCONSISTENT_SHARE` matched no 3D ball (``epipolar``, ``size`` or ``behind_cameras``;
  a clean track has none). Checked as the frames come (after `MIN_PAIRED_FRAMES` such frames,
  so that a stream to the controller stops) and over the whole track.
"""

from __future__ import annotations

import csv
import itertools
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import imageio.v2 as imageio
import numpy as np

from ballcatch.atomic import open_atomic
from ballcatch.config import InputError, PerceptionConfig
from ballcatch.perception.camera import Array, StereoRig
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.perception.stereo import Rejection, StereoFrame, StereoTracker

CSV_HEADER = ("t", "x", "y", "z", "quality")


class VideoError(InputError):
    """The videos cannot be read, or do not fit each other or the calibration."""


class StereoMismatchError(VideoError):
    """The two videos do not look like a stereo pair of the calibration's rig."""


#: Stereo-match failures that mean the two images disagree (below_floor is a prop on the floor).
INCONSISTENT_REASONS = ("epipolar", "size", "behind_cameras")
#: Largest share of frames with ball candidates in both images that match no 3D ball.
MAX_INCONSISTENT_SHARE = 0.2
#: Frames with candidates in both images before the share is judged while tracking.
MIN_PAIRED_FRAMES = 20
#: Range of the blobs' mean area over the area the calibration and the ball radius predict
#: (about 0.98 for a clean track; 0.8 is a depth 12 % too small, 1.25 one 11 % too large).
SIZE_RATIO_RANGE = (0.8, 1.25)
#: Mean absolute difference (grey levels, on 1/8-size images) below which two frames are equal.
_IDENTICAL_MAD = 1.0


def _identical(image1: np.ndarray, image2: np.ndarray) -> bool:
    small1, small2 = (
        cv2.resize(image, None, fx=0.125, fy=0.125, interpolation=cv2.INTER_AREA)
        for image in (image1, image2)
    )
    return float(cv2.absdiff(small1, small2).mean()) < _IDENTICAL_MAD


def _inconsistency(stats: dict[str, int]) -> tuple[int, int, dict[str, int]]:
    """(inconsistent, paired, count per reason) from a `StereoTracker`'s counters."""
    reasons = {r: stats.get(f"rejected {r}", 0) for r in INCONSISTENT_REASONS}
    inconsistent = sum(reasons.values())
    paired = inconsistent + stats.get("measurements", 0) + stats.get("rejected below_floor", 0)
    return inconsistent, paired, {r: n for r, n in reasons.items() if n}


def stereo_mismatch(
    stats: dict[str, int],
    identical: int,
    frames: int,
    size_ratio: Array | None = None,
    min_paired: int = 5,
    min_frames: int = 1,
) -> str | None:
    """Why a track's two videos are not a stereo pair of the rig, or None if they are:
    ``identical`` of ``frames`` frame pairs were equal images; ``stats`` are the
    `StereoTracker`'s counters, ``size_ratio`` its `StereoTracker.size_ratio`. Judged after
    ``min_frames`` frames and ``min_paired`` frames with ball candidates in both images."""
    if frames >= min_frames and identical > frames / 2:
        return (
            f"{identical} of {frames} frame pairs are identical images: the same camera's "
            "video given as left and right?"
        )
    inconsistent, paired, reasons = _inconsistency(stats)
    if paired >= min_paired and inconsistent > MAX_INCONSISTENT_SHARE * paired:
        detail = ", ".join(f"{r} x{n}" for r, n in reasons.items())
        return (
            f"the two views disagree: in {inconsistent} of {paired} frame pairs with a ball "
            f"candidate in both images no pair matches in 3D ({detail}); are left and right "
            "swapped, or is the calibration another rig's?"
        )
    measured = stats.get("measurements", 0)
    low, high = SIZE_RATIO_RANGE
    if size_ratio is not None and measured >= min_paired:
        if not all(low <= r <= high for r in size_ratio):
            percent = " and ".join(f"{100 * r:.0f} %" for r in size_ratio)
            return (
                f"the ball's blobs are {percent} of the size the calibration's depths give "
                f"(over {measured} measurements; expected {100 * low:.0f}-{100 * high:.0f} %): "
                "is the calibration another rig's (baseline, focal length), or the ball's "
                "radius not this ball's?"
            )
    return None


@dataclass(frozen=True)
class VideoTrack:
    """Result of tracking a pair of videos: the measurements, the frame rate (Hz), the number
    of frame pairs read, the tracker's counters, and each camera's blob size over the size the
    ball would have where it was triangulated (geometric mean; `StereoTracker.size_ratio`)."""

    measurements: list[BallMeasurement]
    fps: float
    frames: int
    stats: dict[str, int]
    size_ratio: tuple[float, float] | None = None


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
    calibration: str | os.PathLike | None = None,
) -> VideoTrack:
    """Track the ball through two synchronised videos of camera 1 (``left``) and camera 2.

    ``calibration`` (the rig's file) is only named in the error messages.
    ``on_result`` is called with each frame's result as soon as it is made (e.g. to stream the
    measurements to the controller, and a heartbeat for a frame without one).

    Raises:
        FileNotFoundError: a video is missing.
        VideoError: unreadable video, different frame rates or lengths, or frames whose size
            is not the calibration's image size.
        StereoMismatchError: the videos are not a stereo pair of the calibration's rig
            (swapped, identical, or another rig's calibration; see the module's text).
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
    count = identical = 0
    names = f"{paths[0]} and {paths[1]}" + (f" with {calibration}" if calibration else "")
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
        identical += _identical(image1, image2)
        t = (count - 1) / fps1
        frame = StereoFrame(seq=count - 1, t_capture=t, images=(image1, image2))
        result = tracker.process(frame, t_arrival=t)
        # judged before the result leaves, so that a stream stops at the first sign
        why = stereo_mismatch(
            tracker.stats, identical, count, tracker.size_ratio, MIN_PAIRED_FRAMES, min_frames=5
        )
        if why is not None:
            raise StereoMismatchError(f"{names}: {why} (stopped at frame {count - 1})")
        if isinstance(result, BallMeasurement):
            measurements.append(result)
        if on_result is not None:
            on_result(result)
    why = stereo_mismatch(tracker.stats, identical, count, tracker.size_ratio)
    if why is not None:
        raise StereoMismatchError(f"{names}: {why}")
    ratio = tracker.size_ratio
    return VideoTrack(
        measurements,
        fps1,
        count,
        dict(tracker.stats),
        None if ratio is None else (float(ratio[0]), float(ratio[1])),
    )


def write_track_csv(measurements: list[BallMeasurement], path: str | os.PathLike) -> None:
    """CSV with the header ``t,x,y,z,quality`` (s, m, m, m, -), one row per measurement."""

    with open_atomic(path, "w", newline="") as file:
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
