"""Stereo test footage: a simulated throw seen by the synthetic (or rendered) cameras, written
through a real video encoder (FFmpeg's H.264 via imageio), with the rig's calibration file and
the true ball track. `ballcatch track` must recover the track from these files alone."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import imageio.v2 as imageio
import numpy as np

from ballcatch.atomic import atomic_path, open_atomic
from ballcatch.config import ScenarioConfig, replace
from ballcatch.perception.calibration import save_stereo_calibration
from ballcatch.perception.camera import stereo_rig
from ballcatch.robot.kinematics import Array
from ballcatch.sim.observe import observe_flight

#: A throw that crosses the whole field of view: from near the thrower towards the robot.
DEFAULT_RELEASE = (np.array([0.55, 2.6, 1.4]), np.array([-0.1, -4.2, 2.8]))


@dataclass(frozen=True)
class FlightVideos:
    """Paths of the written files and the number of frames."""

    left: Path
    right: Path
    calibration: Path
    truth: Path
    frames: int


def write_flight_videos(
    cfg: ScenarioConfig,
    out_dir: str | Path,
    p0: Array = DEFAULT_RELEASE[0],
    v0: Array = DEFAULT_RELEASE[1],
    duration: float = 0.8,
    source: str = "synthetic",
    seed: int = 0,
    quality: int = 9,
) -> FlightVideos:
    """Write ``left.mp4`` (camera 1), ``right.mp4`` (camera 2), ``stereo.yaml`` and
    ``truth.csv`` (t, x, y, z of the ball at every frame) to ``out_dir``.

    ``quality`` is imageio's FFmpeg quality (0-10; 10 is nearly lossless). No frame is dropped
    (a video has no gaps); the frame rate is ``cfg.cameras.rate_hz``. A frame is exposed at the
    first plant step on or after k / rate (up to one plant step late): ``truth.csv`` holds
    those true exposure times, while a reader of the video assumes k / rate.
    """
    if source not in ("synthetic", "rendered"):
        raise ValueError(f"source: videos need images, 'synthetic' or 'rendered', got {source!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg = replace(cfg, perception=replace(cfg.perception, drop_probability=0.0))
    flight = observe_flight(cfg, p0, v0, duration, source=source, seed=seed, keep_frames=True)
    paths = FlightVideos(
        left=out / "left.mp4",
        right=out / "right.mp4",
        calibration=out / "stereo.yaml",
        truth=out / "truth.csv",
        frames=len(flight.frames),
    )
    for index, path in ((0, paths.left), (1, paths.right)):
        with atomic_path(path) as tmp:
            _write_video(imageio, tmp, flight, index, cfg.cameras.rate_hz, quality)
    save_stereo_calibration(stereo_rig(cfg.cameras), paths.calibration)
    with open_atomic(paths.truth, "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(("t", "x", "y", "z"))
        for t, p in zip(flight.frame_times, flight.true_positions, strict=True):
            writer.writerow([f"{t:.6f}", *(f"{x:.6f}" for x in p)])
    return paths


def _write_video(imageio, path, flight, index: int, fps: float, quality: int) -> None:
    writer = imageio.get_writer(
        str(path),
        "ffmpeg",
        fps=fps,
        codec="libx264",
        quality=quality,
        macro_block_size=16,
        ffmpeg_log_level="error",
    )
    try:
        for frame in flight.frames:
            writer.append_data(np.asarray(frame.images[index]))  # synthetic: drawn whole
    finally:
        writer.close()
