"""The image of a sphere under a pinhole camera: an ellipse, not a circle around the projection.

The rays through the outline of a sphere (centre c in camera coordinates, radius r) form a cone
tangent to it: ``(x . c)^2 = |x|^2 (|c|^2 - r^2)`` for ray directions x. On the image plane this
is the conic ``x^T A x = 0`` with ``A = (|c|^2 - r^2) I - c c^T`` in normalised coordinates and
``K^-T A K^-1`` in pixels. Its centre, which is also the centroid of the filled blob, lies
outwards of the projection of c (DESIGN.md, pitfalls): by about 1 px near the image edge for the
basketball at 3 m, a few millimetres after triangulation. `centroid_offset` gives that shift so
that a tracker can correct its measurement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ImageEllipse:
    """An ellipse in pixel coordinates (OpenCV convention: pixel centres at integers).

    Attributes:
        centre: (2,) px.
        semi_axes: (2,) semi-major, semi-minor axis, px.
        angle: direction of the major axis from the image x axis, rad.
    """

    centre: Array
    semi_axes: Array
    angle: float


def sphere_conic(K: Array, p_cam: Array, radius: float) -> Array:
    """Pixel conic (3, 3) of the outline of a sphere at ``p_cam`` (3,) m, camera frame.

    Points u = (x, y, 1) inside the outline have ``u^T C u > 0``.
    """
    c = np.asarray(p_cam, dtype=float)
    if c[2] <= 0.0 or c @ c <= radius**2:
        raise ValueError("sphere_conic: the sphere must be in front of the camera, not around it")
    A = (c @ c - radius**2) * _EYE3 - np.outer(c, c)
    K_inv = _inverse(K)
    return -(K_inv.T @ A @ K_inv)


_EYE3 = np.eye(3)
_EYE3.flags.writeable = False

#: Inverses of the camera matrices seen (a tracker has two), by their bytes.
_INVERSES: dict[bytes, Array] = {}
_INVERSES_KEPT = 16


def _inverse(K: Array) -> Array:
    """np.linalg.inv(K), computed once per camera matrix (read-only)."""
    K = np.asarray(K, dtype=float)
    key = K.tobytes() + bytes(str(K.shape), "ascii")
    inverse = _INVERSES.get(key)
    if inverse is None:
        if len(_INVERSES) >= _INVERSES_KEPT:
            _INVERSES.clear()
        inverse = np.linalg.inv(K)
        inverse.flags.writeable = False
        _INVERSES[key] = inverse
    return inverse


def sphere_ellipse(K: Array, p_cam: Array, radius: float) -> ImageEllipse:
    """The ellipse that a sphere at ``p_cam`` (camera frame, m) of ``radius`` makes in the image.

    Valid while the whole cone lies in front of the camera (the ball is not at 90 degrees off the
    axis); no lens distortion.
    """
    C = sphere_conic(K, p_cam, radius)
    M = C[:2, :2]
    centre = -np.linalg.solve(M, C[:2, 2])
    # u^T C u = (u - centre)^T M (u - centre) + level; M is negative definite, level > 0
    level = centre @ M @ centre + 2.0 * C[:2, 2] @ centre + C[2, 2]
    eigenvalues, eigenvectors = np.linalg.eigh(M)  # ascending: most negative (minor axis) first
    semi_axes = np.sqrt(-level / eigenvalues)[::-1]
    major = eigenvectors[:, 1]
    return ImageEllipse(
        centre=centre, semi_axes=semi_axes, angle=float(np.arctan2(major[1], major[0]))
    )


def sphere_ellipse_centre(K: Array, p_cam: Array, radius: float) -> Array:
    """`sphere_ellipse`'s centre (2,) px alone: the same numbers, without the axes."""
    C = sphere_conic(K, p_cam, radius)
    return -np.linalg.solve(C[:2, :2], C[:2, 2])


def project_point(K: Array, p_cam: Array) -> Array:
    """Pinhole projection (2,) px of a camera-frame point (3,), no distortion."""
    uvw = K @ np.asarray(p_cam, dtype=float)
    return uvw[:2] / uvw[2]


def centroid_offset(K: Array, p_cam: Array, radius: float) -> Array:
    """Ellipse centre minus projected centre (2,) px for a sphere at ``p_cam`` (camera frame)."""
    return sphere_ellipse_centre(K, p_cam, radius) - project_point(K, p_cam)
