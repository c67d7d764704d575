"""The plant's cameras: frame timing and the three image sources.

This is the plant side of the wall: these classes read the ball's true position to produce what
the cameras would deliver (`StereoFrame`: images, or for ``projected`` noisy pixel centres). The
controller side sees only the frames, through `ballcatch.perception.stereo.StereoTracker`.

* ``rendered``: MuJoCo offscreen rendering of the scene cameras (software EGL on a CPU: about
  0.2-0.6 s per 1280x1024 frame here; for validation, not campaigns).
* ``synthetic``: `ballcatch.sim.synthetic` ray casts the ball (compiled kernels, about 0.15 ms
  per camera) into images drawn on demand (`ballcatch.sim.synthetic.SyntheticImage`): the
  tracker's 180x180 window costs about 0.05 ms with sensor noise, the whole frame 3-4 ms
  (docs/synthetic-images.md).
* ``projected``: no image: the projected ball centre plus Gaussian pixel noise of
  ``cameras.pixel_noise`` px (microseconds). Far noisier than the colour tracker on the
  ``synthetic`` images at the default 0.5 px (docs/perception.md); ``ideal`` is its former
  name, still accepted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np

from ballcatch.config import FORMER_SOURCE_NAMES, PERCEPTION_SOURCES, ScenarioConfig
from ballcatch.perception.camera import Array, StereoRig
from ballcatch.perception.stereo import StereoFrame
from ballcatch.sim.synthetic import SyntheticImageConfig, stereo_imagers
from ballcatch.sim.world import World


class StereoSource(Protocol):
    """Produces the frame pair the cameras capture now."""

    name: str

    def capture(self, world: World, seq: int) -> StereoFrame: ...


class ProjectedSource:
    """Projected ball centre (with the lens model) plus N(0, sigma^2) pixel noise per axis."""

    name = "projected"

    def __init__(self, rig: StereoRig, radius: float, pixel_noise: float, rng: np.random.Generator):
        self.rig, self.radius, self.pixel_noise, self.rng = rig, radius, pixel_noise, rng

    def capture(self, world: World, seq: int) -> StereoFrame:
        x, y, z = world.truth_ball_position()
        seen = [camera.sees_ball_at(x, y, z, self.radius) for camera in self.rig]
        noise = self._noise(2 * sum(seen))
        pixels: list[Array | None] = []
        for camera, visible in zip(self.rig, seen, strict=True):
            if not visible:
                pixels.append(None)
                continue
            u, v = camera.pixel(x, y, z)
            if noise:  # the camera's two draws, in the order of separate draws per camera
                u, v = u + noise.pop(0), v + noise.pop(0)
            pixels.append(np.array([u, v]))
        return StereoFrame(seq=seq, t_capture=world.time, pixels=(pixels[0], pixels[1]))

    def _noise(self, n: int) -> list[float]:
        """``n`` N(0, pixel_noise^2) draws, px, in one call (the numbers of n separate ones);
        none without noise."""
        if not (n and self.pixel_noise):
            return []
        return self.rng.normal(0.0, self.pixel_noise, n).tolist()


#: `ProjectedSource`'s former name.
IdealSource = ProjectedSource


class RenderedSource:
    """MuJoCo's offscreen rendering of the two scene cameras at full resolution."""

    name = "rendered"

    def __init__(self, world: World):
        first = world.cameras.camera1
        self.renderer = mujoco.Renderer(world.model, height=first.height, width=first.width)
        self.names = tuple(camera.name for camera in world.cameras)

    def capture(self, world: World, seq: int) -> StereoFrame:
        images = []
        for name in self.names:
            self.renderer.update_scene(world.data, camera=name)
            images.append(self.renderer.render().copy())
        return StereoFrame(seq=seq, t_capture=world.time, images=(images[0], images[1]))

    def close(self) -> None:
        self.renderer.close()


class SyntheticSource:
    """`ballcatch.sim.synthetic` images of both cameras, with motion blur from the true ball
    velocity."""

    name = "synthetic"

    def __init__(
        self,
        rig: StereoRig,
        radius: float,
        rng: np.random.Generator,
        config: SyntheticImageConfig | None = None,
    ):
        self.imagers = stereo_imagers(tuple(rig), radius, config or SyntheticImageConfig(), rng)

    def capture(self, world: World, seq: int) -> StereoFrame:
        ball = world.truth_ball()
        images = tuple(imager.capture(ball.position, ball.velocity) for imager in self.imagers)
        return StereoFrame(seq=seq, t_capture=world.time, images=(images[0], images[1]))


def make_source(name: str, cfg: ScenarioConfig, world: World, rng: np.random.Generator):
    """The image source called ``name`` (one of `ballcatch.config.PERCEPTION_SOURCES`, or a
    former name of one in `FORMER_SOURCE_NAMES`) for ``world``."""
    name = FORMER_SOURCE_NAMES.get(name, name)
    if name == "projected":
        return ProjectedSource(world.cameras, cfg.ball.radius, cfg.cameras.pixel_noise, rng)
    if name == "synthetic":
        p = cfg.perception
        config = SyntheticImageConfig(
            noise_std=p.synthetic_noise,
            n_clutter=p.synthetic_clutter,
            n_distractors=p.synthetic_distractors,
        )
        return SyntheticSource(world.cameras, cfg.ball.radius, rng, config)
    if name == "rendered":
        return RenderedSource(world)
    raise ValueError(f"source: expected one of {', '.join(PERCEPTION_SOURCES)}, got {name!r}")


@dataclass
class FrameClock:
    """When the cameras expose, when a measurement arrives, which frames are lost.

    Frames are exposed every 1/rate s from ``t0``; a measurement arrives ``latency + U(0,
    jitter)`` s after its exposure; each frame pair is lost with ``drop_probability``.
    """

    rate_hz: float
    latency: float
    jitter: float
    drop_probability: float
    rng: np.random.Generator
    t0: float = 0.0

    @classmethod
    def from_config(cls, cfg: ScenarioConfig, rng: np.random.Generator, t0: float = 0.0):
        return cls(
            cfg.cameras.rate_hz,
            cfg.cameras.latency,
            cfg.perception.latency_jitter,
            cfg.perception.drop_probability,
            rng,
            t0,
        )

    def frame_time(self, seq: int) -> float:
        """Exposure time of frame ``seq``, s."""
        return self.t0 + seq / self.rate_hz

    def arrival_time(self, t_capture: float) -> float:
        """When a measurement of a frame exposed at ``t_capture`` reaches the controller, s."""
        extra = self.rng.uniform(0.0, self.jitter) if self.jitter > 0.0 else 0.0
        return t_capture + self.latency + extra

    def dropped(self) -> bool:
        """Whether the next frame pair is lost (draws from the generator only if it can be)."""
        return self.drop_probability > 0.0 and self.rng.random() < self.drop_probability
