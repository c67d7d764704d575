"""The colour tracker: threshold, opening, moments, window search, rejection, recovery."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ballcatch.config import PerceptionConfig
from ballcatch.perception.tracker import ColorTracker, Detection, NoDetection, label_blobs

W, H = 1280, 1024
ORANGE = (217, 89, 20)  # RGB, the ball's hue (OpenCV H ~ 11)
YELLOW = (242, 204, 26)  # the arm's


def scene(balls=(), boxes=(), noise=0.0, rng=None):
    """Grey background with filled discs (centre (x, y), radius) and orange boxes."""
    image = np.full((H, W, 3), 90, np.uint8)
    image[H // 2 :] = 120  # a floor-like lower half
    for (x, y), r in balls:
        # draw with 4 bits of sub-pixel precision so that centroids are sub-pixel exact
        cv2.circle(image, (round(x * 16), round(y * 16)), round(r * 16), ORANGE, -1, cv2.LINE_8, 4)
    for x0, y0, x1, y1 in boxes:
        image[y0:y1, x0:x1] = ORANGE
    if noise:
        image = np.clip(image + rng.normal(0, noise, image.shape), 0, 255).astype(np.uint8)
    return image


@pytest.fixture
def tracker():
    return ColorTracker(PerceptionConfig(), W, H)


def test_finds_the_ball_with_subpixel_centroid(tracker):
    d = tracker.process(scene([((640.3, 400.7), 30)]))
    assert isinstance(d, Detection) and d.full_frame
    np.testing.assert_allclose(d.centroid, [640.3, 400.7], atol=0.1)
    assert d.area == pytest.approx(np.pi * 30**2, rel=0.05)  # cv2.circle rounds outwards
    assert d.fill_ratio == pytest.approx(np.pi / 4, abs=0.03)
    assert d.quality > 0.95


def test_switches_to_a_window_placed_by_linear_prediction(tracker):
    positions = [(300.0 + 25 * k, 500.0 - 12 * k) for k in range(6)]
    results = [tracker.process(scene([(p, 25)])) for p in positions]
    assert results[0].full_frame and not any(r.full_frame for r in results[1:])
    for r, p in zip(results, positions, strict=True):
        np.testing.assert_allclose(r.centroid, p, atol=0.15)
    # after two detections the window is centred on the extrapolated position
    x0, y0, x1, y1 = tracker.predicted_window()
    predicted = 2 * np.array(positions[-1]) - positions[-2]
    assert (x1 - x0, y1 - y0) == (180, 180)
    np.testing.assert_allclose([(x0 + x1) / 2, (y0 + y1) / 2], predicted, atol=1.0)
    assert tracker.stats["window_searches"] == 5 and tracker.stats["full_searches"] == 1


def test_window_stays_inside_the_image_at_the_border(tracker):
    for p in ((60.0, 60.0), (45.0, 50.0)):
        assert isinstance(tracker.process(scene([(p, 25)])), Detection)
    x0, y0, x1, y1 = tracker.predicted_window()
    assert (x0, y0, x1, y1) == (0, 0, 180, 180)


def test_recovers_with_a_full_search_when_the_ball_jumps(tracker):
    tracker.process(scene([((300.0, 300.0), 25)]))
    tracker.process(scene([((310.0, 300.0), 25)]))
    d = tracker.process(scene([((1000.0, 800.0), 25)]))  # far outside the window
    assert isinstance(d, Detection) and d.full_frame
    np.testing.assert_allclose(d.centroid, [1000.0, 800.0], atol=0.15)
    assert tracker.stats["lost_in_window"] == 1


def test_no_ball_is_a_value_not_an_exception(tracker):
    result = tracker.process(scene())
    assert isinstance(result, NoDetection) and result.reason == "no_pixels"
    assert not tracker.tracking
    assert tracker.process(np.zeros((10, 10, 3), np.uint8)).reason == "bad_image"


def test_implausible_blobs_are_rejected_and_counted(tracker):
    # a long orange bar (wrong shape), a big orange slab (wrong size) and a ball-sized square
    # (fills its bounding box: a box, not a disc), no ball
    boxes = [(100, 100, 400, 115), (600, 100, 900, 400), (300, 600, 360, 660)]
    result = tracker.process(scene(boxes=boxes))
    assert isinstance(result, NoDetection) and result.reason == "implausible"
    assert tracker.stats["rejected_implausible"] == 3


def test_blob_nearest_the_predicted_position_wins(tracker):
    tracker.process(scene([((300.0, 400.0), 25)]))
    tracker.process(scene([((360.0, 400.0), 25)]))  # moving +60 px per frame: predicted 420
    # a decoy nearer the last centroid than the ball, but farther from the predicted position
    d = tracker.process(scene([((420.0, 400.0), 25), ((360.0, 455.0), 25)]))
    np.testing.assert_allclose(d.centroid, [420.0, 400.0], atol=0.15)


def test_distractor_of_the_ball_colour_does_not_drag_the_centroid(tracker):
    image = scene([((700.2, 450.6), 28)], boxes=[(100, 100, 400, 115)])
    d = tracker.process(image)
    np.testing.assert_allclose(d.centroid, [700.2, 450.6], atol=0.1)


def test_ball_mostly_out_of_view_is_rejected(tracker):
    result = tracker.process(scene([((-15.0, 500.0), 30)]))  # 3/4 of the ball cut off
    assert isinstance(result, NoDetection) and result.reason == "truncated"
    assert tracker.stats["rejected_truncated"] == 1


@pytest.mark.parametrize("cut", [0.3, 0.4, 0.5])
@pytest.mark.parametrize("side", ["left", "right", "top", "bottom"])
def test_ball_cut_by_the_border_is_measured_from_its_rim(tracker, cut, side):
    # a disc (no camera given: the rim is fitted with a circle) cut by `cut` of its diameter
    r, along = 40.0, 500.3
    inside = r - 2 * r * cut - 0.5  # centre from the border (pixel edges at -0.5, W - 0.5)
    centre = {
        "left": (inside, along),
        "right": (W - 1 - inside, along),
        "top": (along, inside),
        "bottom": (along, H - 1 - inside),
    }[side]
    d = tracker.process(scene([(centre, r)]))
    assert isinstance(d, Detection) and tracker.stats["rim_fits"] == 1
    rim_error = np.linalg.norm(d.centroid - centre)
    assert rim_error < 0.5
    # the cut blob's centroid, what the moments would give, is off by a large fraction of r
    mask = np.all(scene([(centre, r)]) == ORANGE, axis=2)
    ys, xs = np.nonzero(mask)
    assert np.linalg.norm([xs.mean() - centre[0], ys.mean() - centre[1]]) > 20 * rim_error + 5
    assert d.rim_fraction == pytest.approx(1 - np.arccos(1 - 2 * cut) / np.pi, abs=0.05)
    assert d.extent == pytest.approx(2 * r, abs=2)
    assert d.quality < 0.7  # a full view has > 0.95


def test_a_box_cut_by_the_border_is_not_a_ball(tracker):
    result = tracker.process(scene(boxes=[(0, 400, 50, 470)]))  # square, in the left border
    assert isinstance(result, NoDetection) and result.reason == "truncated"


def test_blob_cut_by_the_window_is_searched_in_full(tracker):
    tracker.process(scene([((300.0, 300.0), 25)]))
    tracker.process(scene([((300.0, 300.0), 25)]))  # predicted: stays at (300, 300)
    d = tracker.process(scene([((300.0 + 95, 300.0), 25)]))  # straddles the window's edge
    assert isinstance(d, Detection) and d.full_frame
    np.testing.assert_allclose(d.centroid, [395.0, 300.0], atol=0.15)
    assert tracker.stats["cut_by_window"] == 1


def test_a_small_blob_at_the_window_edge_does_not_force_full_searches(tracker):
    tracker.process(scene([((500.0, 500.0), 25)]))
    tracker.process(scene([((500.0, 500.0), 25)]))
    patch = (585, 495, 597, 507)  # a small orange patch across the window's right edge
    for _ in range(5):
        d = tracker.process(scene([((500.0, 500.0), 25)], boxes=[patch]))
        assert isinstance(d, Detection) and not d.full_frame
    assert tracker.stats["cut_by_window"] == 0


def test_opening_removes_speckle_noise(tracker, rng):
    image = scene([((640.0, 512.0), 30)], noise=4.0, rng=rng)
    speckle = rng.integers(0, [W, H], size=(400, 2))
    image[speckle[:, 1], speckle[:, 0]] = ORANGE  # single orange pixels everywhere
    d = tracker.process(image)
    np.testing.assert_allclose(d.centroid, [640.0, 512.0], atol=0.2)


def test_yellow_arm_is_not_the_ball(tracker):
    image = scene()
    image[300:700, 500:560] = YELLOW
    assert tracker.process(image).reason == "no_pixels"


def test_window_grows_for_a_ball_close_to_the_camera(tracker):
    # a ball 0.8 m from the camera: about 200 px across, more than the 180 px window
    positions = [(500.0 + 20 * k, 500.0) for k in range(4)]
    results = [tracker.process(scene([(p, 100)])) for p in positions]
    assert all(isinstance(r, Detection) for r in results)
    assert not any(r.full_frame for r in results[1:])  # tracked in a (grown) window
    x0, y0, x1, y1 = results[-1].window
    assert x1 - x0 >= 1.5 * 200 and y1 - y0 >= 1.5 * 200


def test_a_ball_leaving_the_image_is_followed_in_the_window_to_its_rim(tracker):
    r = 40.0
    xs = [180.0 - 30.0 * k for k in range(7)]  # the last two cut by the left border
    results = [tracker.process(scene([((x, 500.0), r)])) for x in xs]
    assert all(isinstance(d, Detection) for d in results)
    assert not any(d.full_frame for d in results[1:])  # the window follows it out
    for d, x in zip(results, xs, strict=True):
        np.testing.assert_allclose(d.centroid, [x, 500.0], atol=0.5)
    assert [d.rim_fraction < 1 for d in results] == [False] * 5 + [True] * 2
    assert results[-1].quality < results[-2].quality < results[-3].quality == results[0].quality


@pytest.mark.parametrize("cut", [0.2, 0.3, 0.5])
@pytest.mark.parametrize("direction_deg", [0, 45, 120])
def test_ball_partly_hidden_in_front_is_measured_from_its_rim(tracker, cut, direction_deg):
    # a yellow bar (the arm) in front of the ball hides `cut` of its diameter
    centre, r = np.array([640.3, 400.7]), 40.0
    image = scene([(tuple(centre), r)])
    n = np.array([np.cos(np.radians(direction_deg)), np.sin(np.radians(direction_deg))])
    ys, xs = np.mgrid[0:H, 0:W]
    along = (xs - centre[0]) * n[0] + (ys - centre[1]) * n[1]
    across = -(xs - centre[0]) * n[1] + (ys - centre[1]) * n[0]
    start = r * (1 - 2 * cut)
    image[(along > start) & (along < start + 2 * r) & (np.abs(across) < r + 20)] = YELLOW
    d = tracker.process(image)
    assert isinstance(d, Detection) and tracker.stats["occluded_rim_fits"] == 1
    rim_error = np.linalg.norm(d.centroid - centre)
    assert rim_error < 0.5
    mask = np.all(image == ORANGE, axis=2)
    ys, xs = np.nonzero(mask)
    assert np.linalg.norm([xs.mean() - centre[0], ys.mean() - centre[1]]) > 10 * rim_error + 3
    assert d.rim_fraction == pytest.approx(1 - np.arccos(1 - 2 * cut) / np.pi, abs=0.05)
    assert d.quality < 0.6


def test_the_blob_labelling_is_opencvs_connected_components_with_stats():
    """Labels (numbered as OpenCV numbers them), stats and centroids, bit for bit."""
    rng = np.random.default_rng(0)
    for k in range(600):
        h, w = rng.integers(1, 120, 2)
        mask = (rng.uniform(size=(h, w)) < rng.uniform(0.01, 0.95)).astype(np.uint8) * 255
        if k % 3 == 0:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        if k % 5 == 0:
            mask[: h // 2] = 0
        count, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        mine = label_blobs(mask, cv2.boundingRect(mask))
        assert mine[0] == count
        np.testing.assert_array_equal(mine[1], labels)
        np.testing.assert_array_equal(mine[2][1:], stats[1:])  # the background is not measured
        np.testing.assert_array_equal(mine[3][1:], centroids[1:])
        assert mine[2].dtype == stats.dtype


class _Drawn:
    """An image read by windows (`RegionImage`), counting the pixels it is asked for."""

    def __init__(self, image):
        self.image, self.shape, self.dtype, self.read = image, image.shape, image.dtype, 0

    def region(self, x0, y0, x1, y1):
        self.read += (x1 - x0) * (y1 - y0)
        return self.image[y0:y1, x0:x1].copy()


def test_an_image_read_by_windows_gives_the_same_detections_from_its_windows_alone():
    positions = [(300.0 + 25 * k, 500.0 - 12 * k) for k in range(6)] + [(1000.0, 200.0)]
    arrays, windows = ColorTracker(PerceptionConfig(), W, H), ColorTracker(PerceptionConfig(), W, H)
    for p in positions:
        image = scene([(p, 25)])
        drawn, tracking = _Drawn(image), windows.tracking
        a, b = arrays.process(image), windows.process(drawn)
        assert vars(a).keys() == vars(b).keys()
        for name, value in vars(a).items():
            np.testing.assert_array_equal(value, getattr(b, name), err_msg=name)
        # the window only while tracking; the whole image for a full search
        assert drawn.read == (180 * 180 if tracking else 0) + (W * H if a.full_frame else 0)
    assert windows.stats == arrays.stats
