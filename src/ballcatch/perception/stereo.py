"""From a stereo frame to a ball measurement: tracker per camera, triangulation, checks.

`StereoFrame` is what crosses the wall from the plant's cameras to the controller side: either
the two images (``rendered``, ``synthetic``, or real video) or, for the ``ideal`` source, the two
projected ball centres with pixel noise. `StereoTracker` turns it into a `BallMeasurement` or a
`Rejection` with the reason.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ballcatch.config import PerceptionConfig
from ballcatch.perception.camera import Array, StereoRig
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.perception.tracker import ColorTracker, Detection
from ballcatch.perception.triangulation import correct_sphere_centroids, triangulate


@dataclass(frozen=True)
class StereoFrame:
    """One synchronised frame pair.

    Attributes:
        seq: frame number.
        t_capture: exposure time, s.
        images: the two RGB images (height, width, 3) uint8, or None for pixel observations.
        pixels: for the ``ideal`` source, the two measured ball centres (2,) px (None where the
            ball is not in view), distorted pixel coordinates as a camera would see them.
    """

    seq: int
    t_capture: float
    images: tuple[NDArray[np.uint8], NDArray[np.uint8]] | None = None
    pixels: tuple[Array | None, Array | None] | None = None

    def __post_init__(self) -> None:
        if (self.images is None) == (self.pixels is None):
            raise ValueError("StereoFrame: give either images or pixels")


@dataclass(frozen=True)
class Rejection:
    """No measurement from this frame: ``reason`` is ``camera1: <why>``, ``camera2: <why>``,
    ``epipolar`` (the two detections do not match), or ``behind_cameras``."""

    seq: int
    t_capture: float
    reason: str


class StereoTracker:
    """Colour trackers for both cameras, epipolar check and triangulation.

    Args:
        rig: the calibrated cameras.
        cfg: perception parameters (thresholds, window, plausibility, epipolar limit).
        ball_radius: m, for the sphere-centroid correction.
    """

    def __init__(self, rig: StereoRig, cfg: PerceptionConfig, ball_radius: float) -> None:
        self.rig = rig
        self.cfg = cfg
        self.ball_radius = ball_radius
        self.trackers = tuple(ColorTracker(cfg, c.width, c.height) for c in rig)
        self.stats: Counter[str] = Counter()

    def reset(self) -> None:
        for tracker in self.trackers:
            tracker.reset()

    def process(self, frame: StereoFrame, t_arrival: float) -> BallMeasurement | Rejection:
        """Measure the ball in ``frame``; ``t_arrival`` (s) is when the result reaches the
        controller (the caller's latency model or clock)."""
        self.stats["frames"] += 1
        if frame.images is not None:
            detections = [
                t.process(image) for t, image in zip(self.trackers, frame.images, strict=True)
            ]
            for i, d in enumerate(detections, start=1):
                if not isinstance(d, Detection):
                    return self._reject(frame, f"camera{i}: {d.reason}")
            observed = [d.centroid for d in detections]
            quality = min(d.quality for d in detections)
            blob_centroids = True
        else:
            for i, u in enumerate(frame.pixels, start=1):
                if u is None:
                    return self._reject(frame, f"camera{i}: not_in_view")
            observed = list(frame.pixels)
            quality = 1.0
            blob_centroids = False

        u1, u2 = (c.undistort_pixels(u)[0] for c, u in zip(self.rig, observed, strict=True))
        result = triangulate(self.rig, u1, u2)
        if result.epipolar_error > self.cfg.max_epipolar_error:
            self.reset()  # the two trackers may be on different objects
            return self._reject(frame, "epipolar")
        position = result.position
        if blob_centroids and self.cfg.correct_sphere_centroid:
            if not all(c.to_camera(position)[2] > self.ball_radius for c in self.rig):
                return self._reject(frame, "behind_cameras")
            centroids = (u1, u2)
            for _ in range(2):  # the offset is evaluated where the ball was triangulated
                u1, u2 = correct_sphere_centroids(self.rig, *centroids, position, self.ball_radius)
                position = triangulate(self.rig, u1, u2).position
        quality *= 1.0 - 0.5 * result.epipolar_error / self.cfg.max_epipolar_error
        self.stats["measurements"] += 1
        return BallMeasurement(
            seq=frame.seq,
            t_capture=frame.t_capture,
            t_arrival=t_arrival,
            position=position,
            quality=float(np.clip(quality, 0.0, 1.0)),
        )

    def _reject(self, frame: StereoFrame, reason: str) -> Rejection:
        self.stats[f"rejected {reason}"] += 1
        return Rejection(frame.seq, frame.t_capture, reason)
