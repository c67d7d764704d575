"""Stereo triangulation with an epipolar check, and the sphere-centroid correction.

All pixel coordinates here are *ideal* pinhole pixels (lens distortion removed with
`PinholeCamera.undistort_pixels`); positions are in the rig's world frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ballcatch.perception import stereo_kernels
from ballcatch.perception.camera import Array, StereoRig
from ballcatch.perception.sphere import ImageEllipse, centroid_offset, project_point


@dataclass(frozen=True)
class Triangulation:
    """A triangulated point: ``position`` (3,) m, world frame; ``epipolar_error`` px, the
    symmetric distance of the match from the epipolar lines."""

    position: Array
    epipolar_error: float


def epipolar_error(rig: StereoRig, u1: Array, u2: Array) -> float:
    """Mean distance (px) of u2 from the epipolar line of u1 and of u1 from that of u2
    (`epipolar_error_reference`'s numbers, compiled: `ballcatch.perception.stereo_kernels`)."""
    return stereo_kernels.epipolar_error(
        rig.fundamental, np.asarray(u1, dtype=float), np.asarray(u2, dtype=float)
    )


def epipolar_error_reference(rig: StereoRig, u1: Array, u2: Array) -> float:
    """`epipolar_error` with numpy (the kernel is held to it bit for bit)."""
    F = rig.fundamental
    x1 = np.array([u1[0], u1[1], 1.0])
    x2 = np.array([u2[0], u2[1], 1.0])
    line2, line1 = F @ x1, F.T @ x2
    residual = float(x2 @ F @ x1)
    return 0.5 * (abs(residual) / np.hypot(*line2[:2]) + abs(residual) / np.hypot(*line1[:2]))


def triangulate(rig: StereoRig, u1: Array, u2: Array) -> Triangulation:
    """Linear (DLT) triangulation of one ideal-pixel match with OpenCV, world frame."""
    return Triangulation(
        position=triangulate_position(rig, u1, u2), epipolar_error=epipolar_error(rig, u1, u2)
    )


def triangulate_position(rig: StereoRig, u1: Array, u2: Array) -> Array:
    """`triangulate`'s position (3,) m alone, without the epipolar error."""
    c1 = rig.camera1
    P1, P2 = rig.projections
    homogeneous = cv2.triangulatePoints(
        P1, P2, np.asarray(u1, float).reshape(2, 1), np.asarray(u2, float).reshape(2, 1)
    )
    p_cam1 = homogeneous[:3, 0] / homogeneous[3, 0]
    return c1.R_world_cam @ p_cam1 + c1.p_world_cam


def correct_sphere_centroids(
    rig: StereoRig,
    u1: Array,
    u2: Array,
    p_world: Array,
    radius: float,
    ellipses: tuple[ImageEllipse, ImageEllipse] | None = None,
) -> tuple[Array, Array]:
    """Blob centroids (ellipse centres) moved onto the projections of the ball centre.

    The offset between the two depends on where the ball is; it is evaluated at a triangulation
    ``p_world`` (m) from the uncorrected centroids. Up to 5 px near the cameras at the image
    edge, the offset moves the ball by up to a centimetre: one correction leaves about 0.2 mm,
    a second (from the corrected position) a few micrometres. ``ellipses``: the ball's image
    ellipses at ``p_world`` in both cameras, if the caller has them already.
    """
    corrected = []
    for i, (camera, u) in enumerate(((rig.camera1, u1), (rig.camera2, u2))):
        p_cam = camera.to_camera(p_world)
        if ellipses is None:
            offset = centroid_offset(camera.K, p_cam, radius)
        else:
            offset = ellipses[i].centre - project_point(camera.K, p_cam)
        corrected.append(np.asarray(u, float) - offset)
    return corrected[0], corrected[1]
