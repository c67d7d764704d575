"""How precisely the stereo rig locates the ball: Monte Carlo over pixel noise."""

from __future__ import annotations

import numpy as np

from ballcatch.perception.camera import Array, StereoRig
from ballcatch.perception.triangulation import triangulate


def triangulation_error(
    rig: StereoRig,
    points: Array,
    pixel_noise: float,
    samples: int,
    rng: np.random.Generator,
) -> tuple[Array, Array]:
    """Per-axis standard deviation and mean (bias) of the triangulated position, m.

    Each world point (N, 3) is projected into both cameras, ``samples`` times disturbed by
    N(0, pixel_noise^2) per pixel axis and triangulated. Returns ``(std (N, 3), bias (N, 3))``.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    std, bias = np.empty_like(points), np.empty_like(points)
    for i, p in enumerate(points):
        u1, u2 = (camera.project(p)[0] for camera in rig)
        estimates = np.array(
            [
                triangulate(
                    rig,
                    rig.camera1.undistort_pixels(u1 + rng.normal(0, pixel_noise, 2))[0],
                    rig.camera2.undistort_pixels(u2 + rng.normal(0, pixel_noise, 2))[0],
                ).position
                for _ in range(samples)
            ]
        )
        std[i], bias[i] = estimates.std(axis=0), estimates.mean(axis=0) - p
    return std, bias
