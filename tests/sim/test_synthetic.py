"""Synthetic images: the ball's outline against the exact ellipse and MuJoCo's rendering, noise,
motion blur, clutter and distractors, determinism, and balls out of view."""

from __future__ import annotations

import dataclasses

import cv2
import mujoco
import numpy as np
import pytest

from ballcatch.config import ConfigError, ScenarioConfig, replace
from ballcatch.perception.camera import stereo_rig
from ballcatch.perception.sphere import sphere_ellipse
from ballcatch.sim.synthetic import (
    VALIDATION_POSITIONS,
    SyntheticImageConfig,
    SyntheticImager,
    rendered_background,
    stereo_imagers,
)
from ballcatch.sim.world import BALL_BODY, World

RADIUS = ScenarioConfig().ball.radius
CLEAN = SyntheticImageConfig(noise_std=0.0)
POSITIONS = VALIDATION_POSITIONS  # ballcatch.sim.synthetic


@pytest.fixture(scope="module")
def cameras():
    return stereo_rig(ScenarioConfig().cameras)


def orange_mask(image, cfg=ScenarioConfig()):
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    return cv2.inRange(hsv, cfg.perception.hsv_low, cfg.perception.hsv_high)


def ball_blob(image):
    """Centroid (2,) and area of the largest orange connected component (the tracker's view)."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(orange_mask(image))
    assert n >= 2, "no orange blob"
    label = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    moments = cv2.moments((labels == label).astype(np.uint8), binaryImage=True)
    return np.array([moments["m10"], moments["m01"]]) / moments["m00"], int(moments["m00"])


def layer_moments(layer):
    """Coverage-weighted centroid (2,), area and central second moments (xx, yy, xy)."""
    (x0, y0), coverage, _ = layer
    yy, xx = np.mgrid[y0 : y0 + coverage.shape[0], x0 : x0 + coverage.shape[1]]
    m = float(coverage.sum())
    cx, cy = (coverage * xx).sum() / m, (coverage * yy).sum() / m
    second = np.array(
        [
            (coverage * (xx - cx) ** 2).sum(),
            (coverage * (yy - cy) ** 2).sum(),
            (coverage * (xx - cx) * (yy - cy)).sum(),
        ]
    )
    return np.array([cx, cy]), m, second / m


def ellipse_of(camera, p):
    return sphere_ellipse(camera.K, camera.to_camera(np.asarray(p, dtype=float)), RADIUS)


# ---- geometry ---------------------------------------------------------------------------------
def test_outline_is_the_perspective_ellipse(cameras):
    flat = replace(CLEAN, ambient=1.0, headlight_diffuse=0.0, light_diffuse=0.0, specular=0.0)
    for camera in cameras:
        lit = SyntheticImager(camera, RADIUS, CLEAN, np.random.default_rng(0))
        unlit = SyntheticImager(camera, RADIUS, flat, np.random.default_rng(0))
        for p in POSITIONS:
            ellipse = ellipse_of(camera, p)
            centre, area, _ = layer_moments(lit.ball_layer(p))
            # the supersampled coverage is the ellipse itself
            assert np.linalg.norm(centre - ellipse.centre) < 0.02, (camera.name, p)
            assert area == pytest.approx(np.pi * np.prod(ellipse.semi_axes), rel=2e-3)
            # the tracker's view: HSV threshold of the anti-aliased edge, then moments. With flat
            # colour that is the ellipse centre within 0.1 px; with MuJoCo's lighting the darker
            # lower rim leaves the threshold earlier and the centroid moves up by up to 0.2 px
            assert np.linalg.norm(ball_blob(unlit.render(p))[0] - ellipse.centre) < 0.1
            assert np.linalg.norm(ball_blob(lit.render(p))[0] - ellipse.centre) < 0.25


def test_distorted_outline_follows_the_lens(cameras):
    camera = dataclasses.replace(cameras[0], dist=np.array([-0.25, 0.08, 0.001, -0.0015, -0.01]))
    imager = SyntheticImager(camera, RADIUS, CLEAN, np.random.default_rng(0))
    for p in [(0.5, 0.5, 0.8), (0.8, 2.1, 1.9), (-1.5, 0.5, 0.3), (2.5, 0.5, 2.2)]:
        # exact outline: the rim of tangent points through cv2.projectPoints, as a polygon
        c = camera.to_camera(np.array(p))
        d2 = c @ c
        e1 = np.cross(c, [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(c / np.sqrt(d2), e1)
        phi = np.linspace(0.0, 2.0 * np.pi, 4000, endpoint=False)
        rho = RADIUS * np.sqrt(d2 - RADIUS**2) / np.sqrt(d2)
        rim = c * (1 - RADIUS**2 / d2) + rho * (
            np.outer(np.cos(phi), e1) + np.outer(np.sin(phi), e2)
        )
        uv, _ = cv2.projectPoints(rim, np.zeros(3), np.zeros(3), camera.K, camera.dist)
        x, y = uv.reshape(-1, 2).T
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cross = x * yn - xn * y
        area = cross.sum() / 2
        centroid = np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6 * area)
        moved = np.linalg.norm(centroid - cameras[0].project(np.array([p]))[0])
        centre, covered, _ = layer_moments(imager.ball_layer(p))
        assert np.linalg.norm(centre - centroid) < 0.02, (p, moved)
        assert covered == pytest.approx(abs(area), rel=1e-3)
    assert moved > 30.0  # the distortion is not negligible: the image moved by tens of px


# ---- against MuJoCo ---------------------------------------------------------------------------
def compare_with_mujoco(positions):
    """Centroids (ellipse, rendered, synthetic) and areas per position and camera."""
    cfg = ScenarioConfig()
    world = World(cfg, np.random.default_rng(0))
    width, height = cfg.cameras.width, cfg.cameras.height
    backgrounds = [rendered_background(world, c.name, width, height) for c in world.cameras]
    imagers = stereo_imagers(world.cameras, RADIUS, CLEAN, np.random.default_rng(0))
    on_rendered = stereo_imagers(
        world.cameras, RADIUS, CLEAN, np.random.default_rng(0), tuple(backgrounds)
    )
    rows = []
    # one renderer, as render_camera does per call, so that each frame needs no new GL context
    with mujoco.Renderer(world.model, height=height, width=width) as renderer:
        for p in positions:
            world.reset(ball_position=p)
            for i, camera in enumerate(world.cameras):
                renderer.update_scene(world.data, camera=camera.name)
                rendered = ball_blob(renderer.render())
                rows.append(
                    (
                        ellipse_of(camera, p),
                        rendered,
                        ball_blob(imagers[i].render(p)),
                        ball_blob(on_rendered[i].render(p)),
                    )
                )
    return backgrounds, rows


def check_agreement(rows):
    for ellipse, rendered, synthetic, on_rendered in rows:
        # the MuJoCo camera is the camera model: the rendered blob is centred on the ellipse
        assert np.linalg.norm(rendered[0] - ellipse.centre) < 0.5
        assert rendered[1] / (np.pi * np.prod(ellipse.semi_axes)) > 0.97  # not occluded
        for blob in (synthetic, on_rendered):
            assert np.linalg.norm(blob[0] - rendered[0]) < 0.3
            # MuJoCo's sphere is a polygon mesh inside the true sphere: about 1 % less area
            assert 0.995 < blob[1] / rendered[1] < 1.025


def test_synthetic_ball_matches_the_mujoco_rendering():
    backgrounds, rows = compare_with_mujoco([(0.35, 1.2, 1.4), (0.8, -0.3, 1.0)])
    check_agreement(rows)
    for background in backgrounds:  # the ball was moved out of the background's view
        assert not orange_mask(background).any()


@pytest.mark.slow
def test_synthetic_ball_matches_the_mujoco_rendering_everywhere():
    _, rows = compare_with_mujoco(POSITIONS)
    check_agreement(rows)


def test_rendered_background_leaves_the_world_as_it_was():
    cfg = ScenarioConfig()
    world = World(cfg, np.random.default_rng(0))
    world.reset(ball_position=[0.4, 1.0, 1.2], ball_velocity=[0.0, -5.0, 2.0])
    qpos, qvel, t = world.data.qpos.copy(), world.data.qvel.copy(), world.time
    rendered_background(world, "stereo1", 64, 48)
    np.testing.assert_array_equal(world.data.qpos, qpos)
    np.testing.assert_array_equal(world.data.qvel, qvel)
    assert world.time == t
    np.testing.assert_array_equal(world.data.body(BALL_BODY).xpos, [0.4, 1.0, 1.2])


# ---- noise, determinism ------------------------------------------------------------------------
def test_same_seed_gives_the_same_images(cameras):
    config = SyntheticImageConfig(noise_std=3.0, n_clutter=10, n_distractors=3)
    frames = [((0.35, 1.2, 1.4), None), ((0.5, 0.5, 0.8), np.array([2.0, -6.0, 3.0]))]

    def images(seed):
        imagers = stereo_imagers(cameras, RADIUS, config, np.random.default_rng(seed))
        return [im.render(p, v) for p, v in frames for im in imagers]

    a, b, other = images(4), images(4), images(5)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert all(np.any(x != z) for x, z in zip(a, other, strict=True))


def test_noise_is_gaussian_of_the_configured_std_and_off_when_zero(cameras):
    clean = SyntheticImager(cameras[0], RADIUS, CLEAN, np.random.default_rng(0))
    p = (0.35, 1.2, 1.4)
    first = clean.render(p)
    np.testing.assert_array_equal(first, clean.render(p))  # noise off: exactly repeatable
    noisy = SyntheticImager(
        cameras[0], RADIUS, replace(CLEAN, noise_std=4.0), np.random.default_rng(0)
    )
    a, b = noisy.render(p), noisy.render(p)
    assert np.any(a != b)  # fresh noise every frame
    diff = a.astype(float) - first  # the background lies well inside 0..255: no clipping
    assert abs(diff.mean()) < 0.05
    assert diff.std() == pytest.approx(4.0, rel=0.05)
    assert np.abs(diff).max() == round(4.0 * 2.886)  # tails cut at the 1/512 quantile


# ---- clutter and distractors ------------------------------------------------------------------
def test_distractors_have_the_ball_hue_and_clutter_does_not(cameras):
    away = (0.5, 10.0, 1.5)  # behind both cameras
    clutter = SyntheticImageConfig(noise_std=0.0, n_clutter=40)
    image = SyntheticImager(cameras[0], RADIUS, clutter, np.random.default_rng(1)).render(away)
    assert np.any(image != procedural_background_of(cameras[0]))  # clutter was drawn
    assert not orange_mask(image).any()

    config = SyntheticImageConfig(noise_std=0.0, n_distractors=4)
    imagers = stereo_imagers(cameras, RADIUS, config, np.random.default_rng(2))
    assert imagers[0].props == imagers[1].props and len(imagers[0].props) == 4
    for imager in imagers:
        mask = orange_mask(imager.render(away))
        n, _, stats, _ = cv2.connectedComponentsWithStats(mask)
        assert n - 1 >= 2 and stats[1:, cv2.CC_STAT_AREA].max() > 100
        # each distractor's base projects onto or next to an orange blob
        for prop in imager.props:
            u, v = np.rint(imager.camera.project(np.array([prop.base]))[0]).astype(int)
            if 5 <= u < imager.camera.width - 5 and 5 <= v < imager.camera.height - 5:
                assert mask[v - 5 : v + 6, u - 5 : u + 6].any(), prop


def procedural_background_of(camera):
    return SyntheticImager(camera, RADIUS, CLEAN, np.random.default_rng(0)).background


# ---- visibility -------------------------------------------------------------------------------
def test_ball_out_of_view_draws_nothing_and_at_the_edge_draws_what_is_seen(cameras):
    camera = cameras[0]
    imager = SyntheticImager(camera, RADIUS, CLEAN, np.random.default_rng(0))
    c = camera.p_world_cam
    forward, right = camera.R_world_cam[:, 2], camera.R_world_cam[:, 0]
    for p in (
        c - 2.0 * forward,  # behind the camera
        c + 0.05 * right,  # the camera inside the ball
        c + 0.3 * right,  # beside the camera: the outline is unbounded, none of it in view
        c + 3.0 * forward + 5.0 * right,  # far off to the side
        np.array([0.5, 0.5, -5.0]),  # below the field of view
    ):
        assert imager.ball_layer(p) is None
        image = imager.render(p, np.array([3.0, 0.0, 0.0]))
        np.testing.assert_array_equal(image, imager.background)
        assert not orange_mask(image).any()
    # centred on the left image border, 3 m away: only the half inside is drawn
    ray = np.linalg.solve(camera.K, [0.0, 511.5, 1.0])
    p = c + camera.R_world_cam @ (3.0 * ray / np.linalg.norm(ray))
    e = ellipse_of(camera, p)
    area = np.pi * np.prod(e.semi_axes)
    mask = orange_mask(imager.render(p))
    assert mask[:, 0].any()
    assert 0.3 * area < np.count_nonzero(mask) < 0.7 * area


# ---- motion blur ------------------------------------------------------------------------------
def extents(mask, u, w):
    """Extent of a mask's pixels along the unit vectors u and w, px."""
    ys, xs = np.nonzero(mask)
    pts = np.column_stack([xs, ys]).astype(float)
    return np.ptp(pts @ u), np.ptp(pts @ w)


def test_motion_blur_smears_the_ball_along_its_image_velocity(cameras):
    camera = cameras[0]
    config = replace(CLEAN, exposure=0.01)
    p, v = np.array([0.5, 0.8, 1.0]), np.array([6.0, -2.0, 3.0])
    travel = np.subtract(*camera.project(np.array([p + 0.005 * v, p - 0.005 * v])))
    length = np.linalg.norm(travel)
    assert length > 8.0
    u = travel / length
    w = np.array([-u[1], u[0]])
    sharp = SyntheticImager(camera, RADIUS, config, np.random.default_rng(0))
    centre0, area0, second0 = layer_moments(sharp.ball_layer(p))
    sharp_image = sharp.render(p)
    smear0 = extents(np.any(sharp_image != sharp.background, axis=2), u, w)
    blob0 = extents(orange_mask(sharp_image), u, w)
    results = {}
    for method in ("kernel", "subframes"):
        blurred = SyntheticImager(
            camera,
            RADIUS,
            replace(config, blur_method=method),
            np.random.default_rng(0),
        )
        results[method] = layer_moments(blurred.ball_layer(p, v))
        # the smear (pixels changed by more than 3 grey levels) is longer by about the travel;
        # the tracker's blob (HSV threshold, near half coverage) grows much less, since a disc
        # convolved with a segment keeps its half-coverage outline close to the disc's
        image = blurred.render(p, v)
        smear = extents(np.any(np.abs(image.astype(int) - blurred.background) > 3, axis=2), u, w)
        assert smear[0] > smear0[0] + 0.7 * length
        assert smear[1] == pytest.approx(smear0[1], abs=2.0)
        blob = extents(orange_mask(image), u, w)
        assert blob[0] > blob0[0] + 0.05 * length and blob[0] > blob[1]
        assert blob[1] <= blob0[1] + 0.5
    for centre, area, second in results.values():
        assert np.linalg.norm(centre - centre0) < 0.3  # p is the mid-exposure position
        assert area == pytest.approx(area0, rel=5e-3)  # blur spreads the ball, adds nothing
        # a uniform smear over the travel adds |travel|^2 / 12 to the variance along it
        var_along = second[0] * u[0] ** 2 + second[1] * u[1] ** 2 + 2 * second[2] * u[0] * u[1]
        var0 = second0[0] * u[0] ** 2 + second0[1] * u[1] ** 2 + 2 * second0[2] * u[0] * u[1]
        assert var_along - var0 == pytest.approx(length**2 / 12, rel=0.05)
    k, s = results["kernel"], results["subframes"]
    assert np.linalg.norm(k[0] - s[0]) < 0.15
    np.testing.assert_allclose(k[2], s[2], rtol=0.03, atol=0.3)


def test_no_blur_without_velocity_or_exposure(cameras):
    p, v = (0.35, 1.2, 1.4), np.array([1.0, -7.0, 3.0])
    sharp = SyntheticImager(cameras[1], RADIUS, CLEAN, np.random.default_rng(0)).render(p)
    for config in (
        replace(CLEAN, motion_blur=False),
        replace(CLEAN, exposure=0.0),
    ):
        imager = SyntheticImager(cameras[1], RADIUS, config, np.random.default_rng(0))
        np.testing.assert_array_equal(imager.render(p, v), sharp)


# ---- configuration ----------------------------------------------------------------------------
def test_config_is_validated():
    with pytest.raises(ConfigError, match=r"synthetic\.noise_std"):
        SyntheticImageConfig(noise_std=-1.0)
    with pytest.raises(ConfigError, match=r"synthetic\.blur_method"):
        SyntheticImageConfig(blur_method="fast")
    with pytest.raises(ConfigError, match=r"synthetic\.albedo"):
        SyntheticImageConfig(albedo=(1.2, 0.3, 0.1))
    with pytest.raises(ValueError, match="light_direction"):
        SyntheticImageConfig(light_direction=(0.0, 0.0, 0.0))
    assert SyntheticImageConfig(n_clutter=3.0).n_clutter == 3  # coerced like the scenario config
