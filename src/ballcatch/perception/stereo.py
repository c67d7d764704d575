"""From a stereo frame to a ball measurement: tracker per camera, triangulation, checks.

`StereoFrame` is what crosses the wall from the plant's cameras to the controller side: either
the two images (``rendered``, ``synthetic``, or real video) or, for the ``projected`` source,
the two projected ball centres with pixel noise. `StereoTracker` turns it into a
`BallMeasurement` or a `Rejection` with the reason.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ballcatch.config import PerceptionConfig
from ballcatch.perception import stereo_kernels
from ballcatch.perception.camera import Array, StereoRig
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.perception.sphere import sphere_ellipse
from ballcatch.perception.tracker import ColorTracker, Detection, NoDetection
from ballcatch.perception.triangulation import (
    correct_sphere_centroids,
    epipolar_error,
    triangulate,
    triangulate_position,
)


@dataclass(frozen=True)
class StereoFrame:
    """One synchronised frame pair.

    Attributes:
        seq: frame number.
        t_capture: exposure time, s.
        images: the two RGB images (height, width, 3) uint8, or None for pixel observations.
        pixels: for the ``projected`` source, the two measured ball centres (2,) px (None where the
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
    ``epipolar`` (no pair of detections matches), ``below_floor`` (a match, but inside the
    floor: an object standing on it), ``size`` (a match, but no blob is the size the ball would
    have there), or ``behind_cameras``."""

    seq: int
    t_capture: float
    reason: str


#: Candidates per camera considered for the stereo match.
_MAX_CANDIDATES = 4


def _ideal(camera, ray: Array) -> Array:
    """Ideal pixel (2,) of a camera-frame ray."""
    uvw = camera.K @ ray
    return uvw[:2] / uvw[2]


class StereoTracker:
    """Colour trackers for both cameras, stereo matching and triangulation.

    Each tracker proposes its plausible blobs; every pair (up to 4 x 4) is triangulated and
    kept if its epipolar distance is within ``max_epipolar_error`` and both blobs have about
    the area the ball would have at the triangulated position (within ``max_size_mismatch``);
    the pair with the lowest combined cost wins and places both trackers' next windows. With a
    rig registered in the world, a match whose ball centre would lie less than 0.75 radii above
    the floor is refused: ball-coloured objects standing on the floor match in size and
    epipolar geometry as well as the ball does.

    Args:
        rig: the calibrated cameras.
        cfg: perception parameters (thresholds, window, plausibility, epipolar limit).
        ball_radius: m, for the sphere-centroid correction.
    """

    def __init__(self, rig: StereoRig, cfg: PerceptionConfig, ball_radius: float) -> None:
        self.rig = rig
        self.cfg = cfg
        self.ball_radius = ball_radius
        self.trackers = tuple(ColorTracker(cfg, c.width, c.height, c) for c in rig)
        self.stats: Counter[str] = Counter()
        # over the measurements: sum of the log size ratios per camera, and their number
        self.size_log_sum = np.zeros(2)
        self.size_count = 0
        stereo_kernels.warm_up()

    @property
    def size_ratio(self) -> Array | None:
        """(2,) geometric mean over the measurements of each camera's blob area over the area
        the ball would have at its triangulated position; None before a measurement. About 1
        (0.9-1: the shaded bottom of the ball falls below the threshold) for a calibration of
        the rig that took the images; a wrong baseline or focal length moves it."""
        if not self.size_count:
            return None
        return np.exp(self.size_log_sum / self.size_count)

    def reset(self) -> None:
        for tracker in self.trackers:
            tracker.reset()

    def process(self, frame: StereoFrame, t_arrival: float) -> BallMeasurement | Rejection:
        """Measure the ball in ``frame``; ``t_arrival`` (s) is when the result reaches the
        controller (the caller's latency model or clock)."""
        self.stats["frames"] += 1
        if frame.images is not None:
            return self._process_images(frame, t_arrival)
        pixels = frame.pixels
        for i, u in enumerate(pixels, start=1):
            if u is None:
                return self._reject(frame, f"camera{i}: not_in_view")
        c1, c2 = self.rig
        u1, u2 = c1.ideal_pixel(pixels[0]), c2.ideal_pixel(pixels[1])
        error = epipolar_error(self.rig, u1, u2)
        limit = self.cfg.max_epipolar_error
        if error > limit:
            return self._reject(frame, "epipolar")
        position = triangulate_position(self.rig, u1, u2)
        return self._measurement(frame, t_arrival, position, 1.0 - 0.5 * error / limit)

    def _process_images(self, frame: StereoFrame, t_arrival: float) -> BallMeasurement | Rejection:
        found = [t.candidates(image) for t, image in zip(self.trackers, frame.images, strict=True)]
        for i, candidates in enumerate(found, start=1):
            if isinstance(candidates, NoDetection):
                self.reset()
                return self._reject(frame, f"camera{i}: {candidates.reason}")
        best, reason = None, "epipolar"
        for d1 in found[0][:_MAX_CANDIDATES]:
            for d2 in found[1][:_MAX_CANDIDATES]:
                pair = self._match(d1, d2)
                if isinstance(pair, str):
                    if reason == "epipolar":  # report the furthest any pair got
                        reason = pair
                    continue
                if best is None or pair[0] < best[0]:
                    best = (*pair, d1, d2)
        if best is None:
            self.reset()  # the two trackers may be on different objects
            return self._reject(frame, reason)
        _, position, epipolar, log_ratios, d1, d2 = best
        for tracker, detection in zip(self.trackers, (d1, d2), strict=True):
            tracker.commit(detection)
        self.size_log_sum += log_ratios
        self.size_count += 1
        quality = min(d1.quality, d2.quality) * (1.0 - 0.5 * epipolar / self.cfg.max_epipolar_error)
        return self._measurement(frame, t_arrival, position, quality)

    def _match(self, d1: Detection, d2: Detection) -> tuple[float, Array, float, Array] | str:
        """Cost, corrected position, epipolar error and log size ratios (2,) (blob area over
        the area the ball would have there, per camera) of a candidate pair, or why it fails:
        ``epipolar``, ``below_floor``, ``behind_cameras`` or ``size`` (a blob is not the size
        the ball would have there)."""
        u1, u2 = (
            c.undistort_pixels(d.centroid)[0] if d.centre_ray is None else _ideal(c, d.centre_ray)
            for c, d in zip(self.rig, (d1, d2), strict=True)
        )
        result = triangulate(self.rig, u1, u2)
        if result.epipolar_error > self.cfg.max_epipolar_error:
            return "epipolar"
        position = result.position
        if self.rig.registered and position[2] < self.cfg.floor_height + 0.75 * self.ball_radius:
            return "below_floor"
        depths = [c.to_camera(position) for c in self.rig]
        if not all(p[2] > self.ball_radius and p @ p > self.ball_radius**2 for p in depths):
            return "behind_cameras"
        log_ratios = np.zeros(2)
        ellipses = tuple(
            sphere_ellipse(c.K, p, self.ball_radius) for c, p in zip(self.rig, depths, strict=True)
        )
        for i, (ellipse, d) in enumerate(zip(ellipses, (d1, d2), strict=True)):
            if d.centre_ray is not None:  # a rim fit: its outline's size, not the cut blob's
                ratio = (d.extent / (2.0 * ellipse.semi_axes[0])) ** 2
            else:
                ratio = d.area / (np.pi * ellipse.semi_axes[0] * ellipse.semi_axes[1])
            if not 1.0 / self.cfg.max_size_mismatch <= ratio <= self.cfg.max_size_mismatch:
                return "size"
            log_ratios[i] = np.log(ratio)
        rim = (d1.centre_ray is not None, d2.centre_ray is not None)
        if self.cfg.correct_sphere_centroid and not all(rim):
            centroids = (u1, u2)
            for k in range(2):  # the offset is evaluated where the ball was triangulated
                corrected = correct_sphere_centroids(
                    self.rig, *centroids, position, self.ball_radius, ellipses if k == 0 else None
                )
                # a rim fit already gives the ball centre's projection
                u1, u2 = (u if r else c for c, u, r in zip(corrected, centroids, rim, strict=True))
                position = triangulate_position(self.rig, u1, u2)
        cost = result.epipolar_error / self.cfg.max_epipolar_error + np.abs(log_ratios).sum()
        return cost, position, result.epipolar_error, log_ratios

    def _measurement(
        self, frame: StereoFrame, t_arrival: float, position: Array, quality: float
    ) -> BallMeasurement:
        self.stats["measurements"] += 1
        return BallMeasurement(
            seq=frame.seq,
            t_capture=frame.t_capture,
            t_arrival=t_arrival,
            position=position,
            quality=min(max(float(quality), 0.0), 1.0),  # np.clip's number (a NaN stays one)
        )

    def _reject(self, frame: StereoFrame, reason: str) -> Rejection:
        self.stats[f"rejected {reason}"] += 1
        return Rejection(frame.seq, frame.t_capture, reason)
