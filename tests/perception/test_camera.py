"""Cameras, the stereo rig, OpenCV calibration files, and the MuJoCo cameras matching them."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from ballcatch.config import ScenarioConfig
from ballcatch.perception.calibration import (
    CalibrationError,
    load_stereo_calibration,
    save_stereo_calibration,
)
from ballcatch.perception.camera import PinholeCamera, StereoRig, stereo_rig
from ballcatch.perception.sphere import sphere_ellipse
from ballcatch.sim.render import render_camera
from ballcatch.sim.world import World


def test_rig_geometry_follows_the_paper(cfg):
    rig = stereo_rig(cfg.cameras)
    assert rig.baseline == pytest.approx(2.0)
    # camera 1 seen from camera 2: 2 m along camera 2's -x-ish direction, converging axes
    optical_axes = [c.R_world_cam[:, 2] for c in rig]
    assert np.degrees(np.arccos(optical_axes[0] @ optical_axes[1])) > 20  # converging
    # the fundamental matrix maps a world point's two projections onto each other's lines
    p = np.array([0.4, 0.9, 1.1])
    u1, u2 = (np.append(c.project(p)[0], 1.0) for c in rig)
    assert abs(u2 @ rig.fundamental @ u1) < 1e-9


def test_calibration_round_trip_in_opencv_format(tmp_path, cfg):
    rig = stereo_rig(cfg.cameras)
    path = tmp_path / "stereo.yaml"
    save_stereo_calibration(rig, path)
    text = path.read_text()
    for key in ("M1", "D1", "M2", "D2", "R", "T", "image_width", "image_height", "R_world_cam1"):
        assert f"{key}:" in text
    assert "!!opencv-matrix" in text
    loaded = load_stereo_calibration(path)
    assert loaded.registered
    for a, b in zip(rig, loaded, strict=True):
        np.testing.assert_allclose(a.K, b.K)
        np.testing.assert_allclose(a.R_world_cam, b.R_world_cam, atol=1e-12)
        np.testing.assert_allclose(a.p_world_cam, b.p_world_cam, atol=1e-12)
    # OpenCV reads it with its own API and the sample's key names
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    np.testing.assert_allclose(storage.getNode("T").mat().ravel(), rig.T)
    storage.release()


def test_calibration_without_registration_reports_camera1_frame(tmp_path, cfg):
    rig = stereo_rig(cfg.cameras)
    storage = cv2.FileStorage(str(tmp_path / "s.yaml"), cv2.FILE_STORAGE_WRITE)
    storage.write("image_width", 1280)
    storage.write("image_height", 1024)
    for key, value in (("M1", rig.camera1.K), ("M2", rig.camera2.K), ("R", rig.R)):
        storage.write(key, value)
    storage.write("D1", np.zeros((1, 5)))
    storage.write("D2", np.array([[-0.1, 0.01, 0.0, 0.0]]))
    storage.write("T", rig.T.reshape(3, 1))
    storage.release()
    loaded = load_stereo_calibration(tmp_path / "s.yaml")
    assert not loaded.registered
    np.testing.assert_allclose(loaded.camera1.R_world_cam, np.eye(3))
    np.testing.assert_allclose(loaded.camera1.p_world_cam, 0.0)
    np.testing.assert_allclose(loaded.R, rig.R, atol=1e-12)
    np.testing.assert_allclose(loaded.T, rig.T, atol=1e-12)
    assert loaded.camera2.dist.size == 4


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("%YAML:1.0\n---\nimage_width: 1280\n", "missing key"),
        ("not yaml at all: [", "readable"),
    ],
)
def test_bad_calibration_files_name_the_problem(tmp_path, content, message):
    path = tmp_path / "bad.yaml"
    path.write_text(content)
    with pytest.raises(CalibrationError, match=message):
        load_stereo_calibration(path)


def test_calibration_values_are_validated(tmp_path, cfg):
    path = tmp_path / "bad_r.yaml"
    save_stereo_calibration(stereo_rig(cfg.cameras), path)
    # corrupt R into a non-rotation
    text = path.read_text()
    start = text.index("R: !!opencv-matrix")
    data_start = text.index("data: [", start)
    end = text.index("]", data_start)
    path.write_text(text[:data_start] + "data: [ 2., 0., 0., 0., 1., 0., 0., 0., 1." + text[end:])
    with pytest.raises(CalibrationError, match="R is not a rotation"):
        load_stereo_calibration(path)
    with pytest.raises(FileNotFoundError):
        load_stereo_calibration(tmp_path / "missing.yaml")


def test_pinhole_camera_validates_its_parameters():
    with pytest.raises(ValueError, match="dist"):
        PinholeCamera("c", np.eye(3), np.zeros(3), 10, 10, np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="rotation"):
        PinholeCamera("c", np.eye(3), np.zeros(5), 10, 10, 2 * np.eye(3), np.zeros(3))


@pytest.mark.parametrize("dist", [[-0.2, 0.05, 0.001, -0.001, 0.0], [-0.35, 0.15, 0.0, 0.0, 0.0]])
def test_undistort_inverts_the_lens_model(cfg, dist):
    # a strong wide-angle lens too: OpenCV's default 5 iterations leave pixels at the corners
    camera = dataclasses.replace(stereo_rig(cfg.cameras).camera1, dist=np.array(dist))
    ideal = dataclasses.replace(camera, dist=np.zeros(5))
    corners = [[5.0, 5.0], [1270.0, 10.0], [8.0, 1015.0], [1275.0, 1018.0], [640.0, 512.0]]
    rays = np.linalg.solve(ideal.K, np.column_stack([corners, np.ones(5)]).T).T
    p_world = ideal.p_world_cam + 2.0 * rays @ ideal.R_world_cam.T
    np.testing.assert_allclose(
        camera.undistort_pixels(camera.project(p_world)), ideal.project(p_world), atol=1e-3
    )


def test_calibration_round_trip_keeps_distortion(tmp_path, cfg):
    rig = stereo_rig(cfg.cameras)
    rig = StereoRig(
        dataclasses.replace(rig.camera1, dist=np.array([-0.2, 0.05, 0.001, -0.001, 0.01])),
        dataclasses.replace(rig.camera2, dist=np.array([-0.1, 0.02, 0.0, 0.0])),
    )
    save_stereo_calibration(rig, tmp_path / "d.yaml")
    loaded = load_stereo_calibration(tmp_path / "d.yaml")
    for a, b in zip(rig, loaded, strict=True):
        np.testing.assert_allclose(a.dist, b.dist)


def rendered_ball_centroid(world, camera, p_ball):
    world.reset(ball_position=p_ball)
    image = render_camera(world, camera.name, camera.width, camera.height)
    mask = cv2.inRange(cv2.cvtColor(image, cv2.COLOR_RGB2HSV), (0, 120, 20), (16, 255, 255))
    moments = cv2.moments(mask, binaryImage=True)
    assert moments["m00"] > 500, "ball not found in the rendered image"
    return np.array([moments["m10"], moments["m01"]]) / moments["m00"]


def odd_rig(cfg: ScenarioConfig) -> StereoRig:
    """The rig with a calibration-like K: fx != fy and the principal point off centre."""
    cameras = []
    for camera, (dx, dy) in zip(
        stereo_rig(cfg.cameras), ((23.0, -17.0), (-31.0, 12.5)), strict=True
    ):
        K = camera.K.copy()
        K[0, 0] *= 1.04
        K[0, 2] += dx
        K[1, 2] += dy
        cameras.append(dataclasses.replace(camera, K=K))
    return StereoRig(*cameras)


@pytest.mark.parametrize("which", ["configured", "calibrated"])
def test_mujoco_cameras_render_the_ball_where_the_camera_model_puts_it(cfg, which):
    rig = stereo_rig(cfg.cameras) if which == "configured" else odd_rig(cfg)
    world = World(cfg, np.random.default_rng(0), rig=rig)
    for p_ball in ([0.35, 1.2, 1.4], [0.8, -0.3, 0.5]):
        for camera in rig:
            centroid = rendered_ball_centroid(world, camera, p_ball)
            # the blob's centroid is the centre of the sphere's image ellipse, not the
            # projection of the ball centre (about 0.3 px apart here)
            expected = sphere_ellipse(camera.K, camera.to_camera(p_ball), cfg.ball.radius).centre
            np.testing.assert_allclose(centroid, expected, atol=0.5)


def test_mujoco_cannot_render_distortion(cfg):
    rig = stereo_rig(cfg.cameras)
    distorted = StereoRig(
        dataclasses.replace(rig.camera1, dist=np.array([0.1, 0, 0, 0, 0])), rig.camera2
    )
    with pytest.raises(ValueError, match="distortion"):
        World(cfg, np.random.default_rng(0), rig=distorted)


def _cameras(cfg, rng):
    """The default rig's cameras and random ones (with and without the tilt coefficients)."""
    from ballcatch.perception.camera import look_at

    cameras = list(stereo_rig(cfg.cameras))
    for k in range(6):
        p, target = rng.uniform(-3, 3, 3), rng.uniform(-3, 3, 3)
        f = rng.uniform(200, 3000)
        K = [[f * rng.uniform(0.9, 1.1), 0, rng.uniform(200, 800)], [0, f, rng.uniform(200, 600)]]
        cameras.append(
            PinholeCamera(
                "random", np.array([*K, [0, 0, 1]]), np.zeros(14 if k % 2 else 5),
                int(rng.integers(300, 2000)), int(rng.integers(300, 2000)), look_at(p, target), p,
            )
        )  # fmt: skip
    return cameras


def _points_around(camera, rng, n):
    """World points near, in front of, beside and behind ``camera``."""
    ahead = camera.p_world_cam + camera.R_world_cam @ np.array([0.0, 0.0, 3.0])
    near = rng.normal(0.0, 1.0, (n, 3)) * rng.uniform(0.01, 10.0, (n, 1))
    return np.concatenate([camera.p_world_cam + near, ahead + rng.normal(0.0, 1.5, (n, 3))])


def test_pixel_is_project_bit_for_bit(cfg):
    """`PinholeCamera.pixel` does cv2.projectPoints's arithmetic for a camera without
    distortion (and asks cv2 otherwise)."""
    rng = np.random.default_rng(3)
    cameras = _cameras(cfg, rng)
    cameras.append(dataclasses.replace(cameras[0], dist=np.array([0.1, -0.05, 1e-3, 0, 0.01])))
    for camera in cameras:
        points = _points_around(camera, rng, 1500)
        points[:3] = camera.p_world_cam  # zc = 0: cv2 leaves the point unscaled
        points[3] = camera.p_world_cam + camera.R_world_cam @ [1e60, 0.0, 1e-60]  # r^6 overflows
        projected = camera.project(points)
        for p, u in zip(points, projected, strict=True):
            pixel = np.array(camera.pixel(*p.tolist()))
            assert pixel.tobytes() == u.tobytes() or (np.isnan(pixel) == np.isnan(u)).all()


def test_sees_ball_at_answers_as_sees_ball(cfg):
    """`sees_ball_at`'s closed-form outline box decides as `sees_ball`'s ellipse, also for
    balls touching the border (there it asks `sees_ball`), beside and behind the camera."""
    rng = np.random.default_rng(4)
    cameras = _cameras(cfg, rng)
    skewed = cameras[0].K.copy()
    skewed[0, 1] = 2.0
    cameras.append(dataclasses.replace(cameras[0], K=skewed))
    for camera in cameras:
        points = _points_around(camera, rng, 1500)
        for radius in (0.119, 0.03, 0.5):
            seen = camera.sees_ball(points, radius)
            for p, expected in zip(points, seen, strict=True):
                assert camera.sees_ball_at(*p.tolist(), radius) == bool(expected)
        # along rays out of the image: the ball crossing the border, to the last bits
        for _ in range(20):
            inside = camera.p_world_cam + camera.R_world_cam @ [0.0, 0.0, rng.uniform(1, 6)]
            direction = camera.R_world_cam @ [*rng.normal(size=2), 0.0]
            lo, hi = 0.0, 50.0
            for _ in range(80):  # bisect for where the ball leaves the image
                mid = 0.5 * (lo + hi)
                lo, hi = (
                    (mid, hi) if camera.sees_ball(inside + mid * direction, 0.119)[0] else (lo, mid)
                )
            for s in (lo, hi, np.nextafter(lo, 0.0), np.nextafter(hi, 99.0)):
                p = inside + s * direction
                assert camera.sees_ball_at(*p.tolist(), 0.119) == camera.sees_ball(p, 0.119)[0]


def test_ideal_pixel_is_undistort_pixels(cfg):
    rng = np.random.default_rng(5)
    camera = stereo_rig(cfg.cameras).camera1
    distorted = dataclasses.replace(camera, dist=np.array([0.1, -0.05, 1e-3, 0, 0.01]))
    for c in (camera, distorted):
        for u in rng.uniform(0, 1000, (50, 2)):
            assert c.ideal_pixel(u).tobytes() == c.undistort_pixels(u)[0].tobytes()
