"""Watch a free ball flight through the perception pipeline (no catching).

Used to measure perception (3D error, rejections, timing), to make test videos, and by the tests.
The robot holds its home pose; the ball flies from a release state; at every camera frame the
chosen source captures a `StereoFrame` (plant side) and a `StereoTracker` measures it
(controller side); the truth is logged beside it for the evaluation only.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from ballcatch.config import ScenarioConfig
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.perception.stereo import Rejection, StereoFrame, StereoTracker
from ballcatch.robot.kinematics import Array
from ballcatch.sim.imaging import FrameClock, make_source
from ballcatch.sim.tracking import ControlLoop
from ballcatch.sim.world import World

#: Arm straight up over its base: the plate (r 0.17 m) at 1.45 m over the origin, 0.5 m from
#: the plane x = 0.5 m in which the throws fly.
PARKED = np.zeros(6)


@dataclass
class FlightObservation:
    """What perception made of one flight.

    Attributes:
        frame_times: (n,) exposure times of all frames (dropped ones included), s.
        true_positions: (n, 3) true ball centre at those times, m (evaluation only).
        measurements: the measurements, in frame order.
        rejections: frames that gave no measurement, with the reason.
        dropped: frame numbers lost before perception.
        frames: the captured frames, if asked for (images can be large).
        stats: counters of the stereo tracker and both colour trackers.
    """

    frame_times: Array
    true_positions: Array
    measurements: list[BallMeasurement]
    rejections: list[Rejection]
    dropped: list[int]
    frames: list[StereoFrame] = field(default_factory=list)
    stats: Counter[str] = field(default_factory=Counter)

    def errors(self) -> Array:
        """(m, 3) measured minus true position of every measurement, m."""
        index = {round(t, 9): i for i, t in enumerate(self.frame_times)}
        truth = np.array(
            [self.true_positions[index[round(m.t_capture, 9)]] for m in self.measurements]
        )
        measured = np.array([m.position for m in self.measurements])
        return measured - truth if len(measured) else np.zeros((0, 3))


def observe_flight(
    cfg: ScenarioConfig,
    p0: Array,
    v0: Array,
    duration: float,
    source: str | None = None,
    seed: int = 0,
    keep_frames: bool = False,
    robot_q: Array | None = None,
    w0: Array | None = None,
) -> FlightObservation:
    """Fly the ball from ``p0`` (m) with ``v0`` (m/s) and spin ``w0`` (rad/s, world frame,
    default 0) for ``duration`` s and perceive it.

    ``source`` defaults to ``cfg.perception.source``. The seed fixes the noise of the source
    and of the frame clock. The robot holds ``robot_q`` (default: home); `PARKED` keeps it
    upright at the base, out of the way of throws into the catch region.
    """
    rng = np.random.default_rng(seed)
    world = World(cfg, rng)
    robot = world.robot
    q_hold = robot.home if robot_q is None else np.asarray(robot_q, dtype=float)
    loop = ControlLoop.holding(world, cfg, q_hold)
    world.reset(q=q_hold, ball_position=p0, ball_velocity=v0, ball_angular_velocity=w0)
    camera_source = make_source(source or cfg.perception.source, cfg, world, rng)
    clock = FrameClock.from_config(cfg, rng)
    tracker = StereoTracker(world.cameras, cfg.perception, cfg.ball.radius)

    frame_times, truth, measurements, rejections, dropped, frames = [], [], [], [], [], []
    seq = 0
    n_steps = round(duration / world.timestep)
    for _ in range(n_steps + 1):
        if world.time + 1e-9 >= clock.frame_time(seq):
            frame_times.append(world.time)
            truth.append(world.truth_ball().position)
            if clock.dropped():
                dropped.append(seq)
            else:
                frame = camera_source.capture(world, seq)
                if keep_frames:
                    frames.append(frame)
                result = tracker.process(frame, clock.arrival_time(frame.t_capture))
                (measurements if isinstance(result, BallMeasurement) else rejections).append(result)
            seq += 1
        loop.step()
    if hasattr(camera_source, "close"):
        camera_source.close()
    stats = Counter(tracker.stats)
    for i, colour_tracker in enumerate(tracker.trackers, start=1):
        stats.update({f"camera{i} {k}": v for k, v in colour_tracker.stats.items()})
    return FlightObservation(
        frame_times=np.array(frame_times),
        true_positions=np.array(truth),
        measurements=measurements,
        rejections=rejections,
        dropped=dropped,
        frames=frames,
        stats=stats,
    )
