"""Circle and cone fits to part of a ball's outline."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.perception.rim import coverage, fit_circle, fit_cone


@pytest.mark.parametrize("arc_deg", [360, 180, 120])
def test_circle_fit_to_a_noisy_arc(rng, arc_deg):
    angles = np.radians(np.linspace(-arc_deg / 2, arc_deg / 2, 200))
    points = np.column_stack([300.0 + 40.0 * np.cos(angles), 200.0 + 40.0 * np.sin(angles)])
    fit = fit_circle(points + rng.normal(0.0, 0.3, points.shape))
    np.testing.assert_allclose(fit.centre, [300.0, 200.0], atol=0.3)
    assert fit.radius == pytest.approx(40.0, abs=0.3)
    assert fit.rms == pytest.approx(0.3, abs=0.05)
    assert fit.coverage == pytest.approx(
        arc_deg / 360, abs=2.5 / 72
    )  # the ends and the noise reach a bin further


@pytest.mark.parametrize("arc_deg", [360, 180, 120])
def test_cone_fit_to_rays_of_a_sphere_outline(rng, arc_deg):
    axis = np.array([0.6, -0.2, 1.0])
    axis /= np.linalg.norm(axis)
    half_angle = np.arcsin(0.12 / 2.0)  # the ball 2 m away
    e1 = np.cross(axis, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    phi = np.radians(np.linspace(-arc_deg / 2, arc_deg / 2, 200))
    rays = np.cos(half_angle) * axis + np.sin(half_angle) * (
        np.outer(np.cos(phi), e1) + np.outer(np.sin(phi), e2)
    )
    rays *= rng.uniform(0.5, 3.0, (len(rays), 1))  # any length
    fit = fit_cone(rays + rng.normal(0.0, 3e-4, rays.shape) * np.linalg.norm(rays, axis=1)[:, None])
    assert np.degrees(np.arccos(min(fit.axis @ axis, 1.0))) < 0.03
    assert fit.half_angle == pytest.approx(half_angle, rel=0.01)
    assert fit.coverage == pytest.approx(
        arc_deg / 360, abs=2.5 / 72
    )  # the ends and the noise reach a bin further


def test_coverage_counts_five_degree_bins():
    assert coverage(np.radians([0.0, 1.0, 2.0])) == 1 / 72
    assert coverage(np.linspace(0.0, 2 * np.pi, 1000, endpoint=False)) == 1.0
