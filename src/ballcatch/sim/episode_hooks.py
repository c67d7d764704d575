"""Hooks into the episode loop (`ballcatch.sim.episode.EpisodeLoop`), and the in-process path
of the measurements.

An `EpisodeHook` is told of, or may replace, each part of an episode as the loop builds and
steps it (dm_control's ``before_step``/``after_step`` and Gymnasium's wrappers are the model):
the fault injector (`ballcatch.sim.faults.FaultInjector`), the tracker link
(`ballcatch.sim.link_loop.LinkHook`) and the `VideoRecorder` are hooks. Every method of the
base class does nothing (the wrappers return what they are given), so a hook overrides only
what it acts on; the loop calls the hooks in their order.

Order within one episode: ``controller_config`` (before the controller's dynamics model is
made); ``wrap_source``, ``wrap_clock``, ``tracker_rig`` (after the plant's cameras and frame
clock are made), ``measurement_path`` (the path from the tracker to the catcher); ``on_reset``
(everything built, before the first step). Every plant step at time t: ``before_step``; the
frames and measurements due; every control period ``before_control``, ``sense`` (the sensor
reading the controller side gets); then ``after_control``; then the plant steps. At the end
``on_close`` (also after an error) and ``record`` (the episode's result).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import mujoco
import numpy as np

from ballcatch.config import PerceptionConfig, ScenarioConfig
from ballcatch.perception.camera import StereoRig
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.perception.stereo import StereoFrame, StereoTracker
from ballcatch.sensors import RobotSensors
from ballcatch.sim.episode_result import EpisodeResult

if TYPE_CHECKING:
    from ballcatch.sim.episode import EpisodeLoop
    from ballcatch.sim.world import World


class MeasurementPath(Protocol):
    """How a frame pair becomes measurements for the catcher (`TrackerPath` in process, or a
    `ballcatch.sim.link_loop.LinkLoop` through the wire)."""

    def exchange(self, frame: StereoFrame, t_nominal: float) -> list[BallMeasurement]:
        """The measurements ``frame`` yields, each with its arrival time (``t_nominal``: the
        scenario's arrival time of the frame's result, s)."""
        ...

    def close(self) -> None:
        """Release what the path holds."""
        ...


class TrackerPath:
    """The tracker in the episode's process: a frame's measurement (if any) arrives at the
    nominal time.

    Attributes:
        rig: the camera model the tracker triangulates with.
        perception: the tracker's settings.
        radius: the ball radius, m.
    """

    def __init__(self, rig: StereoRig, perception: PerceptionConfig, radius: float) -> None:
        self.rig, self.perception, self.radius = rig, perception, radius
        self.tracker = StereoTracker(rig, perception, radius)

    def exchange(self, frame: StereoFrame, t_nominal: float) -> list[BallMeasurement]:
        result = self.tracker.process(frame, t_nominal)
        return [result] if isinstance(result, BallMeasurement) else []

    def close(self) -> None:
        pass


class EpisodeHook:
    """A hook into an episode's loop (module docstring); each method here does nothing."""

    def controller_config(self, cfg: ScenarioConfig) -> ScenarioConfig:
        """The scenario the controller's dynamics model is made from (its belief)."""
        return cfg

    def wrap_source(self, source):
        """The image source the plant's cameras capture with."""
        return source

    def wrap_clock(self, clock):
        """The frame clock (exposures, arrival times, lost frames)."""
        return clock

    def tracker_rig(self, rig: StereoRig) -> StereoRig:
        """The camera model the tracker triangulates with."""
        return rig

    def measurement_path(self, path: TrackerPath) -> MeasurementPath:
        """The path from the tracker to the catcher (given: the in-process one)."""
        return path

    def on_reset(self, episode: EpisodeLoop) -> None:
        """The episode is built (`EpisodeLoop`'s parts are set), before its first step."""

    def before_step(self, t: float, world: World) -> None:
        """At the start of the plant step at time t (s)."""

    def before_control(self, t: float) -> None:
        """Before the controller side's period at time t (s)."""

    def sense(self, sensors: RobotSensors) -> RobotSensors:
        """The sensor reading the controller side gets."""
        return sensors

    def after_control(self, t: float, world: World) -> None:
        """After the controller side had its turn at time t (every plant step, s), before the
        plant steps on."""

    def on_close(self) -> None:
        """The episode ended (or failed): release what the hook holds."""

    def record(self, result: EpisodeResult) -> EpisodeResult:
        """The episode's result with what the hook adds to it."""
        return result


class VideoRecorder(EpisodeHook):
    """Overview-camera frames at a fixed rate (MuJoCo offscreen rendering, 640 x 480).

    Attributes:
        frames: the frames recorded, each (480, 640, 3) uint8.
    """

    def __init__(self, fps: float) -> None:
        self.period = 1.0 / fps
        self.frames: list[np.ndarray] = []
        self._next = 0.0
        self._renderer = None

    def on_reset(self, episode: EpisodeLoop) -> None:
        self.frames, self._next = [], 0.0
        self._renderer = mujoco.Renderer(episode.world.model, height=480, width=640)

    def after_control(self, t: float, world: World) -> None:
        if t + 1e-9 < self._next:
            return
        self._renderer.update_scene(world.data, camera="overview")
        self.frames.append(self._renderer.render().copy())
        self._next += self.period

    def on_close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
