"""The ``projected`` image source against its first, numpy form: the same frames, bit for bit,
and the generator left where the per-camera draws would leave it."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.perception.camera import stereo_rig
from ballcatch.perception.stereo import StereoFrame
from ballcatch.sim.imaging import ProjectedSource


class _Plant:
    """What `ProjectedSource.capture` reads of a `World`: the ball's position and the time."""

    def __init__(self, position, time: float) -> None:
        self.position, self.time = np.asarray(position, dtype=float), time

    def truth_ball_position(self) -> tuple[float, float, float]:
        x, y, z = self.position.tolist()
        return x, y, z


def _reference_capture(source: ProjectedSource, plant: _Plant, seq: int) -> StereoFrame:
    """`ProjectedSource.capture` as first written (cv2.projectPoints, one draw per camera)."""
    pixels = []
    for camera in source.rig:
        if not camera.sees_ball(plant.position, source.radius)[0]:
            pixels.append(None)
            continue
        u = camera.project(plant.position)[0]
        noise = source.pixel_noise
        pixels.append(u + source.rng.normal(0.0, noise, 2) if noise else u)
    return StereoFrame(seq=seq, t_capture=plant.time, pixels=(pixels[0], pixels[1]))


@pytest.mark.parametrize("pixel_noise", [0.0, 0.5, 3.0])
def test_projected_frames_are_the_numpy_forms(cfg, pixel_noise):
    rig = stereo_rig(cfg.cameras)
    fast = ProjectedSource(rig, cfg.ball.radius, pixel_noise, np.random.default_rng(11))
    slow = ProjectedSource(rig, cfg.ball.radius, pixel_noise, np.random.default_rng(11))
    rng = np.random.default_rng(12)
    # in view of both, of one, of none (beside, behind the cameras)
    points = np.concatenate(
        [rng.uniform([0.2, -0.5, 0.2], [0.8, 2.4, 2.0], (300, 3)), rng.uniform(-6, 6, (300, 3))]
    )
    views = set()
    for seq, p in enumerate(points):
        plant = _Plant(p, 0.01 * seq)
        got, expected = fast.capture(plant, seq), _reference_capture(slow, plant, seq)
        assert (got.seq, got.t_capture, got.images) == (expected.seq, expected.t_capture, None)
        for u, v in zip(got.pixels, expected.pixels, strict=True):
            assert (u is None) == (v is None)
            if u is not None:
                assert u.shape == (2,) and u.tobytes() == v.tobytes()
        views.add(tuple(u is not None for u in got.pixels))
        assert fast.rng.bit_generator.state == slow.rng.bit_generator.state
    assert len(views) >= 3  # both, one and no camera seeing the ball were all tried
