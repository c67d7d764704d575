"""Triangulation, the epipolar check, the sphere-centroid correction, timing of measurements,
a ball cut by the image border measured from its rim."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.optimize import brentq

from ballcatch.config import ScenarioConfig, replace
from ballcatch.perception.camera import stereo_rig
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.perception.sphere import centroid_offset, sphere_ellipse
from ballcatch.perception.stereo import Rejection, StereoFrame, StereoTracker
from ballcatch.perception.triangulation import epipolar_error, triangulate
from ballcatch.sim.imaging import FrameClock
from ballcatch.sim.observe import observe_flight
from ballcatch.sim.synthetic import SyntheticImageConfig, SyntheticImager


@pytest.fixture
def rig(cfg):
    return stereo_rig(cfg.cameras)


def test_noise_free_triangulation_is_exact(rig, rng):
    for p in rng.uniform([0.2, -0.5, 0.2], [0.8, 2.4, 2.0], (200, 3)):
        u1, u2 = (c.project(p)[0] for c in rig)
        result = triangulate(rig, u1, u2)
        np.testing.assert_allclose(result.position, p, atol=1e-9)
        assert result.epipolar_error < 1e-7


def test_epipolar_error_measures_a_vertical_mismatch(rig):
    p = np.array([0.5, 0.8, 1.2])
    u1, u2 = (c.project(p)[0] for c in rig)
    shifted = epipolar_error(rig, u1, u2 + np.array([0.0, 5.0]))
    assert 2.0 < shifted <= 5.0  # a 5 px shift, partly along the (tilted) epipolar line


def test_mismatched_detections_are_rejected(rig, cfg):
    tracker = StereoTracker(rig, cfg.perception, cfg.ball.radius)
    u1 = rig.camera1.project([0.5, 0.8, 1.2])[0]
    u2 = rig.camera2.project([0.3, 0.2, 0.6])[0]  # camera 2 sees another object
    result = tracker.process(StereoFrame(3, 0.02, pixels=(u1, u2)), t_arrival=0.03)
    assert isinstance(result, Rejection) and result.reason == "epipolar"
    assert tracker.stats["rejected epipolar"] == 1


def test_ball_out_of_one_view_is_a_rejection(rig, cfg):
    tracker = StereoTracker(rig, cfg.perception, cfg.ball.radius)
    u1 = rig.camera1.project([0.5, 0.8, 1.2])[0]
    result = tracker.process(StereoFrame(0, 0.0, pixels=(u1, None)), t_arrival=0.01)
    assert isinstance(result, Rejection) and result.reason == "camera2: not_in_view"


def test_sphere_centroid_correction_removes_the_bias(rig, cfg):
    # feed the exact ellipse centres (what a perfect blob tracker measures) for balls near the
    # edge of the view: uncorrected they triangulate millimetres off, corrected much closer
    r = cfg.ball.radius
    on = StereoTracker(rig, cfg.perception, r)
    off = StereoTracker(rig, replace(cfg.perception, correct_sphere_centroid=False), r)
    points = [np.array(p) for p in ([0.56, 2.45, 1.85], [0.3, 2.3, 0.5], [0.9, -0.4, 0.3])]
    errors_on, errors_off = [], []
    for p in points:
        ellipses = [sphere_ellipse(c.K, c.to_camera(p), r) for c in rig]
        centres = tuple(e.centre for e in ellipses)
        areas = tuple(int(np.pi * e.semi_axes.prod()) for e in ellipses)
        assert max(np.linalg.norm(centroid_offset(c.K, c.to_camera(p), r)) for c in rig) > 0.1
        # blob centroids arrive as images would give them: pretend they came from images
        for tracker, errors in ((on, errors_on), (off, errors_off)):
            tracker_result = _process_blob_centroids(tracker, centres, areas)
            errors.append(np.linalg.norm(tracker_result.position - p))
    assert max(errors_off) > 5e-3  # near the cameras, off-axis: the bias is millimetres
    assert max(errors_on) < 2e-5


def _process_blob_centroids(tracker, centres, areas):
    """Run the stereo tracker's image path on given blob centroids and areas."""
    from ballcatch.perception import stereo

    class FakeTracker:
        def __init__(self, c, area):
            self.c, self.area = c, area

        def candidates(self, image):
            return [stereo.Detection(self.c, self.area, 0.785, 1.0, 1.0, (0, 0, 1, 1), True)]

        def commit(self, detection):
            return detection

        def reset(self):
            pass

    tracker.trackers = tuple(FakeTracker(c, a) for c, a in zip(centres, areas, strict=True))
    dummy = np.zeros((1, 1, 3), np.uint8)
    return tracker.process(StereoFrame(0, 0.0, images=(dummy, dummy)), t_arrival=0.0)


def test_frame_clock_latency_jitter_and_drops(rng):
    clock = FrameClock(150.0, 0.010, 0.002, 0.2, rng)
    assert clock.frame_time(150) == pytest.approx(1.0)
    delays = np.array([clock.arrival_time(0.5) - 0.5 for _ in range(2000)])
    assert delays.min() >= 0.010 and delays.max() <= 0.012
    assert delays.mean() == pytest.approx(0.011, abs=2e-4)
    drops = np.mean([clock.dropped() for _ in range(5000)])
    assert drops == pytest.approx(0.2, abs=0.02)


def test_projected_flight_measurements_have_the_configured_noise_and_latency():
    cfg = ScenarioConfig()
    flight = observe_flight(cfg, [0.5, 2.4, 1.4], [0.0, -4.0, 3.0], 0.6, source="projected", seed=3)
    assert len(flight.measurements) == len(flight.frame_times) > 80
    errors = flight.errors()
    # 0.5 px at about 2-3 m: millimetres across, a centimetre or less in depth (y)
    assert np.all(errors.std(axis=0) < [0.005, 0.012, 0.005])
    assert np.all(errors.std(axis=0) > 1e-4)
    latencies = np.array([m.t_arrival - m.t_capture for m in flight.measurements])
    assert latencies.min() >= cfg.cameras.latency
    assert latencies.max() <= cfg.cameras.latency + cfg.perception.latency_jitter
    seqs = [m.seq for m in flight.measurements]
    assert seqs == sorted(seqs) and isinstance(flight.measurements[0], BallMeasurement)


def test_dropped_frames_are_skipped_and_seeded():
    cfg = ScenarioConfig()
    cfg = replace(cfg, perception=replace(cfg.perception, drop_probability=0.3))
    a = observe_flight(cfg, [0.5, 2.4, 1.4], [0.0, -4.0, 3.0], 0.4, source="projected", seed=5)
    b = observe_flight(cfg, [0.5, 2.4, 1.4], [0.0, -4.0, 3.0], 0.4, source="projected", seed=5)
    assert a.dropped == b.dropped and len(a.dropped) > 5
    assert not {m.seq for m in a.measurements} & set(a.dropped)
    np.testing.assert_array_equal(
        [m.position for m in a.measurements], [m.position for m in b.measurements]
    )


def test_a_blob_of_the_wrong_size_is_not_the_ball(rig, cfg):
    """A ball-coloured object that matches epipolarly but is too large for a ball there."""
    p = np.array([0.5, 0.8, 1.2])
    ellipses = [sphere_ellipse(c.K, c.to_camera(p), cfg.ball.radius) for c in rig]
    centres = tuple(e.centre for e in ellipses)
    big = tuple(int(3 * np.pi * e.semi_axes.prod()) for e in ellipses)
    tracker = StereoTracker(rig, cfg.perception, cfg.ball.radius)
    result = _process_blob_centroids(tracker, centres, big)
    assert isinstance(result, Rejection) and result.reason == "size"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ball_coloured_props_are_not_taken_for_the_ball(seed):
    """Synthetic images with 6 ball-coloured props on the floor and 20 clutter shapes: with the
    ball out of view there is no measurement; with the ball in view it is the ball that is
    measured."""
    from ballcatch.sim.imaging import SyntheticSource
    from ballcatch.sim.synthetic import SyntheticImageConfig

    cfg = ScenarioConfig()
    rig = stereo_rig(cfg.cameras)
    rng = np.random.default_rng(seed)
    source = SyntheticSource(
        rig, cfg.ball.radius, rng, SyntheticImageConfig(n_distractors=6, n_clutter=20)
    )
    tracker = StereoTracker(rig, cfg.perception, cfg.ball.radius)
    hidden = tuple(imager.render(np.array([0.5, 10.0, 1.0])) for imager in source.imagers)
    assert isinstance(tracker.process(StereoFrame(0, 0.0, images=hidden), 0.0), Rejection)
    p = np.array([0.5, 0.9, 1.3])
    images = tuple(imager.render(p) for imager in source.imagers)
    result = tracker.process(StereoFrame(1, 0.0067, images=images), 0.0167)
    assert isinstance(result, BallMeasurement)
    np.testing.assert_allclose(result.position, p, atol=0.005)


def _cut_ball(rig, radius, depth, side, cut):
    """World position of a ball at ``depth`` in front of camera 1 whose image is cut by
    ``cut`` of its width by camera 1's ``side`` border (level with the optical centre)."""
    camera = rig.camera1

    def hidden(x):
        ellipse = sphere_ellipse(camera.K, np.array([x, 0.0, depth]), radius)
        a, b = ellipse.semi_axes
        c, s = np.cos(ellipse.angle), np.sin(ellipse.angle)
        half = np.hypot(a * c, b * s)
        lo, hi = ellipse.centre[0] - half, ellipse.centre[0] + half
        out = (-0.5 - lo) if side == "left" else hi - (camera.width - 0.5)
        return out / (hi - lo) - cut

    x = brentq(hidden, -3 * depth, 0.0) if side == "left" else brentq(hidden, 0.0, 3 * depth)
    return camera.R_world_cam @ np.array([x, 0.0, depth]) + camera.p_world_cam


def _rendered(rig, r, p):
    """Both cameras' synthetic images of a ball of radius r at rest at p."""
    return tuple(
        SyntheticImager(c, r, SyntheticImageConfig(), np.random.default_rng(1)).render(
            p, np.zeros(3)
        )
        for c in rig
    )


@pytest.mark.parametrize(
    ("depth", "side", "cut"), [(1.5, "left", 0.5), (2.0, "right", 0.3), (2.0, "right", 0.5)]
)
def test_ball_cut_by_the_image_border_is_measured_from_its_rim(rig, cfg, depth, side, cut):
    r = cfg.ball.radius
    p = _cut_ball(rig, r, depth, side, cut)
    assert rig.camera2.sees_ball(p, r)[0] and not rig.camera1.sees_ball(p, r)[0]
    images = _rendered(rig, r, p)
    tracker = StereoTracker(rig, cfg.perception, r)
    m = tracker.process(StereoFrame(0, 0.0, images=images), t_arrival=0.0)
    assert isinstance(m, BallMeasurement)
    assert tracker.trackers[0].stats["rim_fits"] == 1
    rim_error = np.linalg.norm(m.position - p)
    assert rim_error < 0.002  # a cone fit to the visible rim: within 2 mm
    assert 0.3 < m.quality < 0.6  # the visible fraction of the outline (a full view: > 0.9)
    # the cut blob's centroid, what the moments gave, triangulates centimetres off
    centroids = []
    low, high = (np.array(x, np.uint8) for x in (cfg.perception.hsv_low, cfg.perception.hsv_high))
    for image in images:
        moments = cv2.moments(cv2.inRange(cv2.cvtColor(image, cv2.COLOR_RGB2HSV), low, high), True)
        centroids.append(np.array([moments["m10"], moments["m01"]]) / moments["m00"])
    assert np.linalg.norm(triangulate(rig, *centroids).position - p) > 10 * rim_error + 0.015


def test_a_full_view_keeps_its_centroid_and_quality(rig, cfg):
    r, p = cfg.ball.radius, np.array([0.5, 0.8, 1.2])
    images = _rendered(rig, r, p)
    tracker = StereoTracker(rig, cfg.perception, r)
    m = tracker.process(StereoFrame(0, 0.0, images=images), t_arrival=0.0)
    assert isinstance(m, BallMeasurement) and m.quality > 0.9
    assert np.linalg.norm(m.position - p) < 0.002
    assert all(t.stats["rim_fits"] == 0 for t in tracker.trackers)


@pytest.mark.parametrize(("cut", "direction_deg"), [(0.3, 0.0), (0.4, 135.0)])
def test_ball_partly_hidden_by_the_arm_is_measured_from_its_rim(rig, cfg, cut, direction_deg):
    """The arm (yellow, not the ball's colour) in front of the ball hides part of it in camera 1."""
    r, p = cfg.ball.radius, np.array([0.6, 0.5, 1.1])
    images = list(_rendered(rig, r, p))
    ellipse = sphere_ellipse(rig.camera1.K, rig.camera1.to_camera(p), r)
    centre, size = ellipse.centre, ellipse.semi_axes[1]
    n = np.array([np.cos(np.radians(direction_deg)), np.sin(np.radians(direction_deg))])
    ys, xs = np.mgrid[0 : rig.camera1.height, 0 : rig.camera1.width]
    along = (xs - centre[0]) * n[0] + (ys - centre[1]) * n[1]
    start = size * (1 - 2 * cut)
    images[0] = images[0].copy()
    images[0][(along > start) & (along < start + 2.5 * size)] = (242, 204, 26)
    tracker = StereoTracker(rig, cfg.perception, r)
    m = tracker.process(StereoFrame(0, 0.0, images=tuple(images)), t_arrival=0.0)
    assert isinstance(m, BallMeasurement)
    assert tracker.trackers[0].stats["occluded_rim_fits"] == 1
    rim_error = np.linalg.norm(m.position - p)
    assert rim_error < 0.003
    assert m.quality < 0.6
    low, high = (np.array(x, np.uint8) for x in (cfg.perception.hsv_low, cfg.perception.hsv_high))
    centroids = []
    for image in images:
        moments = cv2.moments(cv2.inRange(cv2.cvtColor(image, cv2.COLOR_RGB2HSV), low, high), True)
        centroids.append(np.array([moments["m10"], moments["m01"]]) / moments["m00"])
    assert np.linalg.norm(triangulate(rig, *centroids).position - p) > 5 * rim_error + 0.01


def _numpy_gemv_fused() -> bool:
    """Whether numpy's matrix times vector on this machine gives the kernel's fused order."""
    from ballcatch.perception.stereo_kernels import fma_gemv3

    rng = np.random.default_rng(7)
    for _ in range(50):
        A, x = rng.normal(size=(3, 3)), rng.normal(size=3)
        if not np.array_equal(A @ x, fma_gemv3(A, x)):
            return False
    return True


def test_epipolar_error_kernel_is_the_numpy_form(rig):
    """The compiled epipolar error is `epipolar_error_reference`'s number, bit for bit where
    numpy's products sum as the kernel does (else to rounding), NaN and inf included."""
    from ballcatch.perception.triangulation import epipolar_error_reference

    class Rig:
        fundamental = rig.fundamental

    rng = np.random.default_rng(8)
    exact = _numpy_gemv_fused()
    for k in range(3000):
        if k % 100 == 0 and k:
            Rig.fundamental = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-8, 0, (3, 3))
        u1, u2 = rng.uniform(-100, 1400, 2), rng.uniform(-100, 1400, 2)
        kernel, reference = epipolar_error(Rig, u1, u2), epipolar_error_reference(Rig, u1, u2)
        if exact:
            assert kernel == reference
        else:
            assert kernel == pytest.approx(reference, rel=1e-12, abs=1e-15)
    Rig.fundamental = np.zeros((3, 3))  # no line at all: 0 / 0
    with np.errstate(invalid="ignore"):
        assert np.isnan(epipolar_error_reference(Rig, u1, u2))
    assert np.isnan(epipolar_error(Rig, u1, u2))


def test_pixel_frames_give_the_measurements_of_the_numpy_path(rig, cfg):
    """The tracker's projected path (ideal pixels as views, the compiled epipolar error, the
    quality clipped on floats) measures as the numpy path did."""
    from ballcatch.perception.triangulation import epipolar_error_reference

    tracker = StereoTracker(rig, cfg.perception, cfg.ball.radius)
    rng = np.random.default_rng(9)
    limit = cfg.perception.max_epipolar_error
    for k, p in enumerate(rng.uniform([0.2, -0.5, 0.2], [0.8, 2.4, 2.0], (300, 3))):
        u1, u2 = (c.project(p)[0] + rng.normal(0.0, 2.0, 2) for c in rig)
        frame = StereoFrame(seq=k, t_capture=0.01 * k, pixels=(u1, u2))
        result = tracker.process(frame, 0.01 * k + 0.02)
        a, b = (c.undistort_pixels(u)[0] for c, u in zip(rig, (u1, u2), strict=True))
        error = epipolar_error_reference(rig, a, b)
        if error > limit:
            assert isinstance(result, Rejection) and result.reason == "epipolar"
            continue
        expected = triangulate(rig, a, b).position
        assert isinstance(result, BallMeasurement)
        assert result.position.tobytes() == expected.tobytes()
        assert result.quality == float(np.clip(1.0 - 0.5 * error / limit, 0.0, 1.0))
