"""The synthetic images drawn on demand and their compiled kernels, bit for bit against numpy:
the PCG64 stream, the noise of a region, the ball's ray casting, the blur kernel, the
compositing, and a window of a `SyntheticImage` against the whole image."""

from __future__ import annotations

import math
import pickle

import cv2
import numpy as np
import pytest

from ballcatch.config import ScenarioConfig, replace
from ballcatch.perception.camera import stereo_rig
from ballcatch.sim import synthetic_kernels as kernels
from ballcatch.sim.synthetic import (
    VALIDATION_POSITIONS,
    SyntheticImage,
    SyntheticImageConfig,
    SyntheticImager,
    _line_kernel,
    _noise_tables,
    stereo_imagers,
)

RADIUS = ScenarioConfig().ball.radius
NOISY = SyntheticImageConfig()  # the default: noise 2 grey levels


@pytest.fixture(scope="module")
def cameras():
    return stereo_rig(ScenarioConfig().cameras)


def _halves(state):
    return (*kernels.halves(state["state"]), *kernels.halves(state["inc"]))


# ---- the PCG64 stream and the noise of a region ---------------------------------------------
def test_the_compiled_pcg64_is_numpys_stream_and_jumps_as_random_raw_draws():
    bit_generator = np.random.PCG64(12345)
    bit_generator.random_raw(7)
    state = bit_generator.state["state"]
    words = kernels.pcg64_words(*_halves(state), 1000)
    np.testing.assert_array_equal(words, bit_generator.random_raw(1000))
    for steps in (0, 1, 2, 63, 491520, 10**9 + 7):
        mult, inc = kernels.pcg64_jump_map(state["inc"], steps)
        reference = np.random.PCG64()
        reference.state = {**bit_generator.state, "state": state}
        if steps < 10**6:
            reference.random_raw(steps)
        else:
            reference.advance(steps)
        assert (mult * state["state"] + inc) % 2**128 == reference.state["state"]["state"]


@pytest.mark.parametrize("width", [1280, 37, 8, 3])
def test_the_noise_of_a_region_is_that_region_of_the_whole_frames_noise(width):
    height = 29
    positive, negative = _noise_tables(2.0)
    table = kernels.noise_table(positive, negative)
    rng = np.random.default_rng(3)
    image = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    image[0, 0] = (0, 3, 255)  # saturated both ways
    bit_generator = np.random.PCG64(5)
    state = bit_generator.state["state"]
    raw = bit_generator.random_raw((image.size + 7) // 8)
    u = raw.view(np.uint8)[: image.size].reshape(image.shape)
    whole = image.copy()
    cv2.add(whole, cv2.LUT(u, positive), dst=whole)
    cv2.subtract(whole, cv2.LUT(u, negative), dst=whole)
    windows = [(0, 0, width, height), (0, 0, 1, 1), (width - 1, height - 1, width, height)]
    for _ in range(20):
        x0, x1 = sorted(rng.integers(0, width + 1, 2))
        y0, y1 = sorted(rng.integers(0, height + 1, 2))
        windows.append((x0, y0, max(x1, x0 + 1), max(y1, y0 + 1)))
    for x0, y0, x1, y1 in windows:
        x1, y1 = min(x1, width), min(y1, height)
        region = image[y0:y1, x0:x1].copy()
        kernels.add_region_noise(region, x0, y0, width, *_halves(state), table)
        np.testing.assert_array_equal(region, whole[y0:y1, x0:x1], err_msg=str((x0, y0, x1, y1)))


# ---- a SyntheticImage: any window is that window of the whole image ---------------------------
@pytest.mark.parametrize(
    "config",
    [
        NOISY,
        SyntheticImageConfig(noise_std=0.0),
        SyntheticImageConfig(n_clutter=15, n_distractors=4),
    ],
)
def test_a_window_of_a_captured_image_is_that_window_of_the_rendered_one(cameras, config):
    captured = stereo_imagers(cameras, RADIUS, config, np.random.default_rng(8))
    rendered = stereo_imagers(cameras, RADIUS, config, np.random.default_rng(8))
    rng = np.random.default_rng(1)
    for p in VALIDATION_POSITIONS[:4]:
        v = rng.normal(0.0, 4.0, 3)
        for lazy, whole_imager in zip(captured, rendered, strict=True):
            image = lazy.capture(p, v)
            whole = whole_imager.render(p, v)  # the generator moved on by the same draws
            assert isinstance(image, SyntheticImage) and image.shape == whole.shape
            u, w = lazy.camera.project(np.asarray(p))[0].astype(int), 180
            x0, y0 = (
                int(np.clip(u[0] - w // 2, 0, 1280 - w)),
                int(np.clip(u[1] - w // 2, 0, 1024 - w)),
            )
            for x0_, y0_, x1_, y1_ in (
                (x0, y0, x0 + w, y0 + w),
                (0, 0, 7, 5),
                (1279, 1000, 1280, 1024),
            ):
                np.testing.assert_array_equal(
                    image.region(x0_, y0_, x1_, y1_), whole[y0_:y1_, x0_:x1_]
                )
            np.testing.assert_array_equal(np.asarray(image), whole)
            np.testing.assert_array_equal(
                image.region(x0, y0, x0 + 9, y0 + 9), whole[y0 : y0 + 9, x0 : x0 + 9]
            )
            assert lazy.rng.bit_generator.state == whole_imager.rng.bit_generator.state


def test_a_captured_image_reads_like_an_array_and_pickles_as_one(cameras):
    imager = SyntheticImager(cameras[0], RADIUS, NOISY, np.random.default_rng(2))
    image = imager.capture((0.5, 0.5, 0.8))
    whole = np.asarray(image)
    assert whole.dtype == np.uint8 and not whole.flags.writeable and image.dtype == np.uint8
    assert image.ndim == 3 and len(image) == 1024 and image.size == whole.size
    copy = image.copy()
    copy[0, 0] = 0  # a writeable copy
    np.testing.assert_array_equal(image[100:110, 5], whole[100:110, 5])
    restored = pickle.loads(pickle.dumps(image))
    assert type(restored) is np.ndarray and restored.flags.writeable
    np.testing.assert_array_equal(restored, whole)
    with pytest.raises(ValueError, match="outside"):
        image.region(0, 0, 1281, 10)


def test_another_bit_generator_draws_the_frames_noise_at_the_capture(cameras):
    """Without PCG64's jump the raw words are drawn at the capture: the same images as
    `render` drew before the images were drawn on demand."""
    imager = SyntheticImager(
        cameras[0], RADIUS, NOISY, np.random.Generator(np.random.MT19937(4)), props=[]
    )
    reference = np.random.Generator(np.random.MT19937(4))
    p = (0.35, 1.2, 1.4)
    image = imager.capture(p)
    raw = reference.bit_generator.random_raw((1024 * 1280 * 3 + 7) // 8)
    clean = SyntheticImager(cameras[0], RADIUS, replace(NOISY, noise_std=0.0), reference, props=[])
    clean = clean.render(p)
    positive, negative = _noise_tables(2.0)
    u = raw.view(np.uint8)[: clean.size].reshape(clean.shape)
    expected = cv2.subtract(cv2.add(clean, cv2.LUT(u, positive)), cv2.LUT(u, negative))
    np.testing.assert_array_equal(image.region(300, 200, 480, 380), expected[200:380, 300:480])
    np.testing.assert_array_equal(np.asarray(image), expected)


# ---- the ball, compiled against numpy ------------------------------------------------------
def _layers_equal(a, b):
    if a is None or b is None:
        return a is b
    return a[0] == b[0] and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])


@pytest.mark.parametrize(
    "config",
    [
        SyntheticImageConfig(),
        SyntheticImageConfig(specular=0.0, supersampling=3),
        SyntheticImageConfig(ambient=0.0, headlight_diffuse=0.0, shininess=5.0),
    ],
)
def test_the_compiled_sphere_is_the_numpy_sphere_bit_for_bit(cameras, config):
    imager = SyntheticImager(cameras[0], RADIUS, config, np.random.default_rng(0))
    camera = imager.camera
    rng = np.random.default_rng(6)
    points = [np.asarray(p) for p in VALIDATION_POSITIONS]
    points += [
        camera.p_world_cam + camera.R_world_cam @ np.array([0.0, 0.0, z]) for z in (0.3, 0.5)
    ]
    points += [
        rng.uniform((-1.0, -1.0, 0.0), (2.0, 3.0, 2.5)) for _ in range(40)
    ]  # some cut, some out
    seen = 0
    for p in points:
        c = camera.to_camera(p)
        for pad in ((0, 0), (3, 1)):
            box = imager._box(c, pad)
            if box is None:
                continue
            compiled = imager._sphere_compiled(c, box)
            compiled = None if compiled is None else (box[:2], compiled[..., 0], compiled[..., 1:])
            assert _layers_equal(compiled, imager._sphere_cast(c, box)), (p, pad)
            seen += compiled is not None
    assert seen > 20


def test_a_box_wholly_on_the_ball_is_covered():
    """A ball filling the whole box (the band is empty) is covered, as in numpy."""
    camera = stereo_rig(replace(ScenarioConfig().cameras, width=64, height=48))[0]
    imager = SyntheticImager(camera, RADIUS, SyntheticImageConfig(), np.random.default_rng(0))
    c = np.array([0.0, 0.0, 0.4])
    box = imager._box(c)
    assert box == (0, 0, 64, 48)
    layer = imager._sphere_compiled(c, box)
    assert layer is not None and np.all(layer[..., 0] == 1.0)
    reference = imager._sphere_cast(c, box)
    np.testing.assert_array_equal(layer[..., 0], reference[1])
    np.testing.assert_array_equal(layer[..., 1:], reference[2])


def _line_kernel_numpy(travel):
    """`_line_kernel` as it was written in numpy (np.linspace, np.add.at)."""
    dx, dy = float(travel[0]), float(travel[1])
    kx, ky = math.ceil(abs(dx) / 2.0) + 1, math.ceil(abs(dy) / 2.0) + 1
    kernel = np.zeros((2 * ky + 1, 2 * kx + 1))
    n = max(2, math.ceil(math.hypot(dx, dy) * 10.0) + 1)
    s = np.linspace(-0.5, 0.5, n)
    x, y = kx + s * dx, ky + s * dy
    ix, iy = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - ix, y - iy
    for oy, wy in ((0, 1.0 - fy), (1, fy)):
        for ox, wx in ((0, 1.0 - fx), (1, fx)):
            np.add.at(kernel, (iy + oy, ix + ox), wx * wy)
    return (kernel / kernel.sum()).astype(np.float32)


def test_the_blur_kernel_and_the_compositing_are_numpys_bit_for_bit():
    rng = np.random.default_rng(0)
    travels = [rng.normal(0.0, scale, 2) for scale in (0.3, 3.0, 30.0) for _ in range(300)]
    travels += [np.array([0.0, 0.0]), np.array([5.0, 0.0]), np.array([0.0, -2.5])]
    for travel in travels:
        np.testing.assert_array_equal(_line_kernel(travel), _line_kernel_numpy(travel))
    for k in range(200):
        h, w = rng.integers(1, 60, 2)
        under = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        coverage = rng.choice([0.0, 0.25, 0.5, 1.0, rng.uniform()], (h, w)).astype(np.float32)
        premultiplied = (rng.uniform(0, 1, (h, w, 3)) * coverage[..., None]).astype(np.float32)
        if k % 2:  # the views of one stack, as the blurred layer comes
            stack = np.concatenate([coverage[..., None], premultiplied], axis=-1)
            coverage, premultiplied = stack[..., 0], stack[..., 1:]
        patch = under.astype(np.float32)
        patch *= 1.0 - coverage[..., None]
        patch += premultiplied * 255.0
        expected = np.clip(np.rint(patch), 0, 255).astype(np.uint8)
        np.testing.assert_array_equal(kernels.composite(under, coverage, premultiplied), expected)
