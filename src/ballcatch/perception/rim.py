"""Measuring a ball from the visible part of its outline (a rim cut by the image border).

The centroid of a cut blob is pulled towards the visible part: half a ball cut off moves it by
0.42 radii. The outline itself is still where it was, so the ball is measured from the points of
its outline that are not on the cut: a circle fit to those points in the image
(`fit_circle`), or, with the camera known, a cone fit to their rays (`fit_cone`). The rays
through a sphere's outline make one angle with the ray to its centre, so their unit vectors lie
on a plane: fitting that plane is exact under perspective, where the outline near the image
edge is an ellipse 1.4 times longer than wide and a circle fit would be biased by pixels.

Both fits are algebraic (a plane or Kasa's circle, linear least squares) refined by a few
Gauss-Newton steps on the geometric residual (px, or rad along the outline), so arcs down to
a third of the outline are fitted without the algebraic fits' shrinkage.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Angular bins of the outline for the visible fraction (5 degrees each).
_BINS = 72


@dataclass(frozen=True)
class CircleFit:
    """A circle in the image: ``centre`` (2,) px, ``radius`` px, ``rms`` residual px, and
    ``coverage``: the fraction of the outline (in 5 degree bins) that holds fitted points."""

    centre: Array
    radius: float
    rms: float
    coverage: float


@dataclass(frozen=True)
class ConeFit:
    """A circular cone of rays from the optical centre: ``axis`` (3,) unit ray to the ball
    centre (camera frame), ``half_angle`` rad (``asin(radius / distance)`` for a sphere),
    ``rms`` residual rad, and ``coverage`` as for `CircleFit`."""

    axis: Array
    half_angle: float
    rms: float
    coverage: float


def coverage(angles: Array) -> float:
    """Fraction of the 72 five-degree bins of the circle that hold at least one angle (rad)."""
    bins = np.floor(np.mod(angles, 2.0 * np.pi) / (2.0 * np.pi) * _BINS).astype(int)
    return float(np.unique(np.clip(bins, 0, _BINS - 1)).size / _BINS)


def fit_circle(points: Array, iterations: int = 5) -> CircleFit:
    """Least-squares circle through image points (N, 2), N >= 3: Kasa's algebraic fit, then
    Gauss-Newton on the distances from the circle."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) < 3:
        raise ValueError("fit_circle: at least 3 points")
    origin = p.mean(axis=0)
    q = p - origin  # conditioning
    A = np.column_stack([2.0 * q, np.ones(len(q))])
    (cx, cy, c), *_ = np.linalg.lstsq(A, np.sum(q**2, axis=1), rcond=None)
    centre = np.array([cx, cy])
    radius = float(np.sqrt(max(c + centre @ centre, 0.0)))
    for _ in range(iterations):
        d = q - centre
        dist = np.hypot(d[:, 0], d[:, 1])
        dist = np.where(dist > 0.0, dist, 1e-12)
        residual = dist - radius
        J = np.column_stack([-d / dist[:, None], -np.ones(len(q))])
        step, *_ = np.linalg.lstsq(J, -residual, rcond=None)
        centre, radius = centre + step[:2], radius + float(step[2])
        if np.abs(step).max() < 1e-9:
            break
    d = q - centre
    residual = np.hypot(d[:, 0], d[:, 1]) - radius
    return CircleFit(
        centre=centre + origin,
        radius=abs(radius),
        rms=float(np.sqrt(np.mean(residual**2))),
        coverage=coverage(np.arctan2(d[:, 1], d[:, 0])),
    )


def _basis(axis: Array) -> tuple[Array, Array]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


def fit_cone(rays: Array, iterations: int = 5) -> ConeFit:
    """Least-squares circular cone through rays (N, 3) (camera frame, any length, N >= 3):
    the plane through their unit vectors, then Gauss-Newton on the angles from the cone."""
    x = np.asarray(rays, dtype=float).reshape(-1, 3)
    if len(x) < 3:
        raise ValueError("fit_cone: at least 3 rays")
    x = x / np.linalg.norm(x, axis=1, keepdims=True)
    mean = x.mean(axis=0)
    _, _, vt = np.linalg.svd(x - mean, full_matrices=False)
    axis = vt[-1]
    if axis @ mean < 0.0:
        axis = -axis
    half_angle = float(np.arccos(np.clip(axis @ mean, -1.0, 1.0)))
    for _ in range(iterations):
        e1, e2 = _basis(axis)
        cosine = np.clip(x @ axis, -1.0, 1.0)
        sine = np.sqrt(np.maximum(1.0 - cosine**2, 1e-24))
        residual = np.arccos(cosine) - half_angle
        # d acos(x . n) / d n = -x / sin; n moves in its tangent plane (e1, e2)
        J = np.column_stack([-(x @ e1) / sine, -(x @ e2) / sine, -np.ones(len(x))])
        step, *_ = np.linalg.lstsq(J, -residual, rcond=None)
        axis = axis + step[0] * e1 + step[1] * e2
        axis /= np.linalg.norm(axis)
        half_angle += float(step[2])
        if np.abs(step).max() < 1e-12:
            break
    residual = np.arccos(np.clip(x @ axis, -1.0, 1.0)) - half_angle
    e1, e2 = _basis(axis)
    return ConeFit(
        axis=axis,
        half_angle=abs(half_angle),
        rms=float(np.sqrt(np.mean(residual**2))),
        coverage=coverage(np.arctan2(x @ e2, x @ e1)),
    )


def cone_inliers(
    rays: Array, tolerance: float, samples: int = 128, seed: int = 0
) -> NDArray[np.bool_] | None:
    """The rays (N, 3) on one cone that holds every other ray inside it (RANSAC): the rim of a
    ball whose outline is partly another object's edge (an occluder in front of the ball cuts
    into its blob, so its edge lies inside the ball's outline). ``tolerance``: rad, the
    largest angle of an inlier from the cone (and of any ray outside it). None without any
    such cone among the ``samples`` cones through three rays (seeded: repeatable)."""
    x = np.asarray(rays, dtype=float).reshape(-1, 3)
    x = x / np.linalg.norm(x, axis=1, keepdims=True)
    if len(x) < 3:
        return None
    triples = np.random.default_rng(seed).integers(0, len(x), (samples, 3))
    a, b, c = (x[triples[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    norm = np.linalg.norm(normal, axis=1)
    good = norm > 1e-15
    normal = normal[good] / norm[good, None]
    normal *= np.sign(np.sum(normal * a[good], axis=1))[:, None]
    half_angle = np.arccos(np.clip(np.sum(normal * a[good], axis=1), -1.0, 1.0))
    residual = np.arccos(np.clip(x @ normal.T, -1.0, 1.0)) - half_angle  # (N, candidates)
    inlier = np.abs(residual) <= tolerance
    outside = np.count_nonzero(residual > tolerance, axis=0)
    score = np.where(outside <= 0.02 * len(x), np.count_nonzero(inlier, axis=0), -1)
    if not len(score) or score.max() < 3:
        return None
    return inlier[:, int(np.argmax(score))]
